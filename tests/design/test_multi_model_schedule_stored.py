"""The stored lqi-split-mm schedules (tools/design/results/compare/gains/lqi-split-mm.parm,
and lqi-split-mm-bat_paper.parm for the second vehicle), checked on the linear plant
independently of the search that made them: the nominal loop decays at >= 0.02 /s (the
issue's target) at the points and half-way between them, and benign vehicles of the example
campaign (tools/experiments/results/campaign/kept/vehicles, and bat_paper/lqi-split/vehicles)
that the vehicle's lqi-split gains destabilise are held by it; the nominal rolls no more in
the cross gust than with lqi-split's gains. bat35's nominal decays at >= 0.02 /s on an
undamped tether too; bat_paper's does not (+0.008 /s at 6 m/s: the campaign README)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import pytest

from firmware.gain_schedule import GainSchedule
from firmware.parameters import read_parm
from plant_sim.force_ratio import VEHICLES_DIR
from plant_sim.vehicle import load_vehicle
from tools.design.envelope_design import interpolated_decay

REPO = Path(__file__).resolve().parents[2]
GAINS = REPO / "tools" / "design" / "results" / "compare" / "gains"
CAMPAIGN = REPO / "tools" / "experiments" / "results" / "campaign"


class Case(NamedTuple):
    vehicle: Path | None  # the vehicle file (None: the default, bat35)
    split: str  # its lqi-split schedule (in GAINS)
    mm: str  # its lqi-split-mm schedule
    vehicles: Path  # a campaign's true vehicles
    runs: tuple[int, ...]  # benign ones the lqi-split gains leave unstable (below)


#: per vehicle; ``runs`` are benign vehicles (lines-held growth <= 0.05 /s) of the campaign
#: that the lqi-split gains leave unstable at 10 deg at their run's wind (the campaign
#: README: 95 of bat_paper's 152, 79 of them held by its mm schedule)
VEHICLES = {
    "bat35": Case(None, "lqi-split.parm", "lqi-split-mm.parm", CAMPAIGN / "kept" / "vehicles",
                  (5, 16, 32, 41)),
    "bat_paper": Case(VEHICLES_DIR / "bat_paper.toml", "lqi-split-bat_paper.parm",
                      "lqi-split-mm-bat_paper.parm",
                      CAMPAIGN / "bat_paper" / "lqi-split" / "vehicles", (53, 105, 128, 158)),
}  # fmt: skip


def _wind(vehicles: Path, run: int) -> float:
    import csv

    with (vehicles.parent / "runs.csv").open() as f:
        for r in csv.DictReader(f):
            if int(r["index"]) == run:
                return float(r["wind_mps"])
    raise AssertionError(run)


def _schedules(name: str):
    c = VEHICLES[name]
    return GainSchedule(read_parm(GAINS / c.split)), GainSchedule(read_parm(GAINS / c.mm))


@pytest.mark.parametrize("name", VEHICLES)
@pytest.mark.parametrize("wind", [4.0, 7.75, 10.25, 13.75, 18.75, 25.0])
def test_nominal_decays_at_points_and_between(name, wind):
    _, s = _schedules(name)
    v = load_vehicle(VEHICLES[name].vehicle)
    for pitch in (5.0, 6.25, 7.5, 8.75, 10.0):
        assert interpolated_decay(s, v, wind, pitch, 150.0, 0.01) >= 0.02, (wind, pitch)


@pytest.mark.parametrize(("name", "run"), [(n, r) for n, c in VEHICLES.items() for r in c.runs])
def test_benign_vehicles_lqi_split_loses_are_held(name, run):
    vehicles = VEHICLES[name].vehicles
    v = load_vehicle(vehicles / f"run_{run:05d}.toml")
    w = _wind(vehicles, run)
    base, mm = _schedules(name)
    assert interpolated_decay(base, v, w, 10.0, 150.0, 0.01) < 0.0
    for pitch in (5.0, 7.5, 10.0):
        assert interpolated_decay(mm, v, w, pitch, 150.0, 0.01) > 0.0, pitch


def _gust_roll(sched, v, wind, pitch_deg):
    """RMS roll per m/s of cross gust of the firmware's gains from ``sched`` at the point, on
    the continuous loop of the plant linearised there (the roll integral out: no column)."""
    import math

    from plant_sim.trim import trim
    from tools.design import multi_model as mm
    from tools.design.control_design import augmented_continuous
    from tools.design.envelope_design import interpolated_law
    from tools.design.linearise import linearise

    tr = trim(v, wind, 150.0, math.radians(pitch_deg))
    lin = linearise(tr)
    k, kp, ki, c = interpolated_law(sched, wind, pitch_deg, lin)
    a_aug, _ = augmented_continuous(lin.A, lin.B, c, k, kp, ki)
    b_v, b_vdot = mm.lateral_gust_inputs(tr)
    return mm.gust_roll_rms(a_aug, b_v, b_vdot, lin.C[lin.output_rows(["roll"])[0]],
                            mm.gust_time_constant(tr))  # fmt: skip


@pytest.mark.parametrize("name", VEHICLES)
@pytest.mark.parametrize("wind", [6.0, 12.5, 20.0])
def test_nominal_rolls_no_more_in_the_cross_gust_than_lqi_split(name, wind):
    """The search's gust ceiling, checked on the stored gains at schedule points: the
    nominal's RMS roll in the Dryden cross gust no larger than with lqi-split's (the row
    v3 found without it rolled the shroud over at 8 m/s)."""
    v = load_vehicle(VEHICLES[name].vehicle)
    base, mm_ = _schedules(name)
    for pitch in (5.0, 7.5, 10.0):
        assert _gust_roll(mm_, v, wind, pitch) <= 1.001 * _gust_roll(base, v, wind, pitch), pitch


@pytest.mark.parametrize("wind", [4.0, 6.0, 8.0, 12.5, 20.0, 25.0])
def test_nominal_decays_on_an_undamped_tether(wind):
    """The search's undamped-tether floor, checked on the stored gains at schedule points:
    the nominal on a tether with no axial damping (the study's low end; the vehicle file's
    is 0.05) still decays at >= 0.02 /s. v4's stored row, searched without it, grew at
    -0.29 /s at 6 m/s there (and -0.14 /s at 0.02: a limit cycle in turbulence)."""
    from tools.design.multi_model import tether_damping_variant

    v = tether_damping_variant(load_vehicle(), 0.0)
    s = GainSchedule(read_parm(GAINS / "lqi-split-mm.parm"))
    for pitch in (5.0, 7.5, 10.0):
        assert interpolated_decay(s, v, wind, pitch, 150.0, 0.01) >= 0.02, pitch
