"""The stored ``lta hil`` rehearsals (``tools/experiments/results/hil/``) load, and each of
bat_paper's copies is its bat35 rehearsal with only the vehicle changed: the same seed,
wind, steps, sensors and set-points, so the README's two vehicles' rows compare like with
like."""

from dataclasses import fields
from pathlib import Path

import pytest
from rig_files import REPO

from plant_sim.scenario import load_scenario

HIL = REPO / "tools/experiments/results/hil"


@pytest.mark.parametrize("wind", [8, 15, 25])
def test_bat_paper_rehearsal_is_bat35s_with_the_vehicle_changed(wind):
    base = load_scenario(HIL / f"rehearsal_w{wind}.toml")
    other = load_scenario(HIL / f"rehearsal_bat_paper_w{wind}.toml")
    assert base.vehicle_file is None
    assert Path(other.vehicle_file).resolve() == REPO / "plant_sim/vehicles/bat_paper.toml"
    same = [f.name for f in fields(base) if f.name not in ("path", "vehicle_file")]
    differ = [n for n in same if getattr(base, n) != getattr(other, n)]
    assert not differ, differ
    assert base.wind.mean_speed == pytest.approx(wind) and len(base.setpoints) == 1
