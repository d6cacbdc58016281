"""The DBC's load-cell frames carry every vehicle file's tensions: the Tension signal reads to
at least twice the file's working load (an overload is measured, not saturated into a
frozen reading that the firmware takes for a lost load cell), at 1 N, the resolution every
stored trajectory rests on. bat_paper's lines work to 93.7 kN; the 16-bit signal read to
50 kN, and at 20-25 m/s "load cell N lost" fired in 7 of 9 flights."""

import glob
import tomllib

import pytest

from firmware.can.database import load_database
from plant_sim.force_ratio import VEHICLES_DIR
from plant_sim.vehicle import load_vehicle

# The flying vehicles: the files with tethers (paper_force_ratio.toml is the force-ratio case
# alone, not a 6-DOF vehicle).
VEHICLE_FILES = [
    p for p in sorted(glob.glob(str(VEHICLES_DIR / "*.toml")))
    if "tethers" in tomllib.loads(open(p).read())
]  # fmt: skip


def tension_signals():
    db = load_database()
    return [db.get_message_by_name(f"LoadCell{n}").get_signal_by_name("Tension") for n in (1, 2, 3)]


def test_the_tension_signal_is_one_newton_from_zero():
    for sig in tension_signals():
        assert sig.scale == 1 and sig.offset == 0 and sig.minimum == 0
        assert not sig.is_signed
        assert 2**sig.length - 1 >= sig.maximum  # the range fits the field


@pytest.mark.parametrize("path", VEHICLE_FILES, ids=lambda p: p.rsplit("/", 1)[-1])
def test_every_vehicle_s_overload_is_in_range(path):
    working = load_vehicle(path).data["tethers"]["working_load"]
    for sig in tension_signals():
        assert sig.maximum >= 2.0 * working, (sig.maximum, working)


def test_both_vehicle_files_are_checked():
    names = {p.rsplit("/", 1)[-1] for p in VEHICLE_FILES}
    assert {"bat35.toml", "bat_paper.toml"} <= names
