"""Shared fixtures: the default vehicle file, read straight from disk (so that hand
calculations use the file's own numbers, not the model's parameter array), the loaded
vehicle, the rig's parameter files (``rig_params``) and the loopback CAN hub (``hub``).
Plain helpers (scenario builder, in-process flight) are in ``rig_files``."""

import tomllib
from pathlib import Path

import pytest
from rig_files import DATA, REPO, session_params

from firmware.parameters import read_parm
from plant_sim.vehicle import load_vehicle
from tools.rig.can_hub import start_hub

BAT35_PATH = REPO / "plant_sim" / "vehicles" / "bat35.toml"


@pytest.fixture(scope="session")
def bat35_path() -> Path:
    """Path of the shipped default vehicle file."""
    return BAT35_PATH


@pytest.fixture()
def bat35_data() -> dict:
    """The default vehicle file parsed by tomllib (a fresh copy per test: free to modify)."""
    return tomllib.loads(BAT35_PATH.read_text())


@pytest.fixture(scope="session")
def vehicle():
    """The default vehicle, loaded and validated once."""
    return load_vehicle()


@pytest.fixture(scope="session")
def rig_params(tmp_path_factory):
    """``rig_params(scenario_path)`` -> (gains.parm, rig.parm): the gain schedule designed
    once per session, and the scenario's rig calibration."""
    return lambda scenario_path: session_params(tmp_path_factory, scenario_path)


@pytest.fixture(scope="session")
def short_values(rig_params) -> dict:
    """The parameter values ``tests/data/short.toml`` is flown with in one process: the
    session's gain schedule under the scenario's rig calibration (``run_in_process``'s
    ``params``). A fresh copy per use is the caller's to make before changing it."""
    gains, rig = rig_params(DATA / "short.toml")
    return {**read_parm(gains), **read_parm(rig)}


@pytest.fixture(scope="module")
def hub():
    """The loopback CAN relay hub on 127.0.0.1, one per test module."""
    with start_hub() as h:
        yield h
