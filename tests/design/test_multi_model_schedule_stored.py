"""The stored lqi-split-mm schedule (tools/design/results/compare/gains/lqi-split-mm.parm),
checked on the linear plant independently of the search that made it: the nominal loop
decays at >= 0.02 /s (the issue's target) at the points and half-way between them, and
benign vehicles of the example campaign (tools/experiments/results/campaign/kept/vehicles)
that lqi-split's gains destabilise are held by it; the nominal rolls no more in the cross
gust than with lqi-split's gains, and decays at >= 0.02 /s on an undamped tether too."""

from __future__ import annotations

from pathlib import Path

import pytest

from firmware.gain_schedule import GainSchedule
from firmware.parameters import read_parm
from plant_sim.vehicle import load_vehicle
from tools.design.envelope_design import interpolated_decay

REPO = Path(__file__).resolve().parents[2]
GAINS = REPO / "tools" / "design" / "results" / "compare" / "gains"
VEHICLES = REPO / "tools" / "experiments" / "results" / "campaign" / "kept" / "vehicles"


def _wind(run: int) -> float:
    import csv

    with (VEHICLES.parent / "runs.csv").open() as f:
        for r in csv.DictReader(f):
            if int(r["index"]) == run:
                return float(r["wind_mps"])
    raise AssertionError(run)


@pytest.mark.parametrize("wind", [4.0, 7.75, 10.25, 13.75, 18.75, 25.0])
def test_nominal_decays_at_points_and_between(wind):
    s = GainSchedule(read_parm(GAINS / "lqi-split-mm.parm"))
    v = load_vehicle()
    for pitch in (5.0, 6.25, 7.5, 8.75, 10.0):
        assert interpolated_decay(s, v, wind, pitch, 150.0, 0.01) >= 0.02, (wind, pitch)


#: benign vehicles (lines-held growth <= 0.05 /s) that lqi-split's interpolated gains leave
#: unstable at 10 deg at their run's wind (campaign README)
RUNS = (5, 16, 32, 41)


@pytest.mark.parametrize("run", RUNS)
def test_benign_vehicles_lqi_split_loses_are_held(run):
    v = load_vehicle(VEHICLES / f"run_{run:05d}.toml")
    w = _wind(run)
    base = GainSchedule(read_parm(GAINS / "lqi-split.parm"))
    mm = GainSchedule(read_parm(GAINS / "lqi-split-mm.parm"))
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


@pytest.mark.parametrize("wind", [6.0, 12.5, 20.0])
def test_nominal_rolls_no_more_in_the_cross_gust_than_lqi_split(wind):
    """The search's gust ceiling, checked on the stored gains at schedule points: the
    nominal's RMS roll in the Dryden cross gust no larger than with lqi-split's (the row
    v3 found without it rolled the shroud over at 8 m/s)."""
    v = load_vehicle()
    base = GainSchedule(read_parm(GAINS / "lqi-split.parm"))
    mm_ = GainSchedule(read_parm(GAINS / "lqi-split-mm.parm"))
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
