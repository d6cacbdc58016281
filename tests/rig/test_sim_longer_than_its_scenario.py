"""``lta sim --duration`` longer than the scenario's own: the run flies the whole of it
(the plant's wind is drawn for the longer run) instead of failing with an IndexError at
the scenario's end, as it did; a shorter one keeps the scenario's trajectory, to the byte."""

import csv

from rig_files import DATA, scenario_data, session_params

from plant_sim.scenario import write_scenario
from tools import cli


def _last_time(path):
    with open(path) as f:
        return float(list(csv.DictReader(f))[-1]["t_s"])


def test_a_run_longer_than_its_scenario_is_flown_whole(tmp_path, tmp_path_factory):
    gains, _ = session_params(tmp_path_factory, DATA / "quantised_steps.toml")
    sc = tmp_path / "short.toml"
    write_scenario(sc, scenario_data(run={"duration": 2.0}))
    base = ["sim", "--scenario", str(sc), "--params", str(gains)]
    assert cli.main([*base, "--duration", "3", "--out", str(tmp_path / "long")]) == 0
    assert _last_time(tmp_path / "long" / "truth.csv") >= 2.98
    # shorter: the scenario's own draws, so the same trajectory as the full run's start
    assert cli.main([*base, "--out", str(tmp_path / "full")]) == 0
    assert cli.main([*base, "--duration", "1", "--out", str(tmp_path / "part")]) == 0
    full = (tmp_path / "full" / "truth.csv").read_text().splitlines()
    part = (tmp_path / "part" / "truth.csv").read_text().splitlines()
    assert len(part) > 10 and full[: len(part)] == part
