"""The wind's pitch ceiling (firmware/flight_controller.py ``pitch_ceiling``): by hand, and
flown. A high pitch at high wind is a high lift; the shroud flown at 9 deg in the fault
table's turbulence (Dryden scale 0.5) departs in roll and yaw at 16.3 m/s, so the firmware
lowers the pitch its set-point ramp follows as the mean wind rises (ENV_HW_FROM 6 m/s to
ENV_HW_FULL 18 m/s, from ENV_PITCH_MAX 15 deg to ENV_PITCH_HW 5 deg), keeps the operator's
set-point and follows it again when the wind drops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rig_files import DATA, fly_in_process, scenario_data, session_params

from firmware.flight_controller import FlightController, pitch_ceiling
from firmware.parameters import ParamStore
from firmware.schedule_follower import ScheduleFollower
from firmware.setpoint_shaping import shaping_at
from tools.experiments.run_metrics import read_truth


@pytest.mark.parametrize(
    "wind, want_deg",
    [
        (None, 15.0),  # no anemometer frame yet: the static envelope only
        (4.0, 15.0),
        (6.0, 15.0),
        (12.0, 10.0),  # half way from 6 to 18 m/s: half way from 15 to 5 deg
        (16.5, 6.25),  # 15 - 10 * 10.5 / 12
        (18.0, 5.0),
        (25.0, 5.0),
    ],
)
def test_ceiling_by_hand(wind, want_deg):
    p = dict(ParamStore().values)
    assert math.degrees(pitch_ceiling(p, wind)) == pytest.approx(want_deg, abs=1e-12)


def test_ceiling_never_below_the_lowest_pitch_and_off_when_equal():
    p = dict(ParamStore().values)
    p["ENV_PITCH_MIN"] = 7.0
    assert math.degrees(pitch_ceiling(p, 25.0)) == pytest.approx(7.0)
    p = dict(ParamStore().values)
    p["ENV_PITCH_HW"] = p["ENV_PITCH_MAX"]  # the off switch: a flat ceiling
    for w in (4.0, 12.0, 25.0):
        assert math.degrees(pitch_ceiling(p, w)) == pytest.approx(p["ENV_PITCH_MAX"])
    p["ENV_PITCH_HW"], p["ENV_PITCH_MAX"] = 5.0, 3.0  # the static limit stays the lower
    assert math.degrees(pitch_ceiling(p, 12.0)) == pytest.approx(3.0)


def test_limit_before_any_wind_reading_does_not_stop_the_loop():
    """Armed at a measured pitch above ENV_PITCH_MAX before the first anemometer frame: the
    target is held to ENV_PITCH_MAX and the notice says there is no wind reading."""
    fc = FlightController.__new__(FlightController)
    fc.follower = ScheduleFollower(schedule=None)  # the filtered wind lives there: None
    fc.p, fc.wind_f, fc.pitch_limited = dict(ParamStore().values), None, False
    said = []
    fc.event = lambda text, severity="info": said.append(text)
    alt, pitch, roll = fc._pitch_limited((150.0, math.radians(20.0), 0.0))
    assert (alt, roll) == (150.0, 0.0) and math.degrees(pitch) == pytest.approx(15.0)
    assert said == ["pitch limited to 15.0 deg at no wind reading (set-point 20.0 deg kept)"]


def test_cached_ceiling_and_ramp_rates_follow_the_wind_and_every_parameter_change():
    """The control task's ceiling and ramp rates, kept between ticks, are pitch_ceiling's
    and the parameters' after each change of the wind or of a parameter (ParamStore.set)."""
    fc = FlightController.__new__(FlightController)
    fc.follower = ScheduleFollower(schedule=None)
    fc.p, fc._ramp_key, fc._ceiling_key = ParamStore(), None, None
    fc._shaping_scheduled = False
    for name, value, wind in [
        (None, None, None), (None, None, 12.0), (None, None, 12.0), ("ENV_PITCH_HW", 3.0, 12.0),
        (None, None, 16.5), ("ENV_HW_FULL", 20.0, 16.5), ("CTL_ATT_RAMP", 0.7, 16.5),
        ("CTL_ALT_RAMP", 0.3, None),
        # the shaping scheduled on the wind: the ramp follows the wind alone as well
        ("CTL_ATT_RAMP_HW", 0.3, 12.0), (None, None, 13.75), (None, None, 16.5),
        ("CTL_ALT_ACC_HW", 0.2, 16.5), (None, None, 13.0), ("CTL_HW_FULL", 20.0, 13.0),
    ]:  # fmt: skip
        if name is not None:
            assert fc.p.set(name, value) is None
        fc.wind_f = wind
        assert fc._pitch_ceiling() == pitch_ceiling(fc.p, wind)
        acc, att_deg = shaping_at(fc.p, wind)
        att = math.radians(att_deg)
        assert fc._ramp_rates() == (fc.p["CTL_ALT_RAMP"], att, att)
        assert fc._alt_accel == acc
    assert math.degrees(att) == pytest.approx(0.7 + (0.3 - 0.7) * 0.5 / 7.5)  # by hand


def _fly(out, gains, extra=None):
    """180 s from the trim at 16.3 m/s and 9 deg (the plant's initial state), the firmware
    holding the pitch it armed at (9 deg); the mean wind drops to 10 m/s at 130 s."""
    data = scenario_data(
        run={"duration": 180.0, "seed": 1},
        initial={"altitude": 142.6, "pitch": 9.0},
        wind={"mean_speed": 16.3, "turbulence_scale": 0.5,
              "steps": [{"time": 130.0, "delta": -6.3}]},
    )  # fmt: skip
    r, _ = fly_in_process(out, gains, data, extra)
    return r, read_truth(out / "truth.csv"), read_truth(out / "firmware_log.csv")


def test_flown_at_16_mps_the_ceiling_keeps_the_shroud_upright(tmp_path_factory, tmp_path):
    gains, _ = session_params(tmp_path_factory, DATA / "quantised_steps.toml")
    r, truth, fw = _fly(tmp_path / "with", gains)
    # At 16.3 m/s (before the drop) the shroud stays upright; measured 22.5 deg of roll.
    high = truth["t_s"] < 130.0
    roll = np.degrees(np.abs(truth["phi"][high]))
    tens = np.stack([truth[k][high] for k in truth if k.startswith("tension_")], axis=1)
    assert roll.max() < 30.0, roll.max()
    assert tens.min() > 50.0, tens.min()  # no line went slack
    # (The drop itself, 6.3 m/s at once, unloads a line for a moment: after it only the
    # set-point is checked.)
    # Before the drop the ramp sits on the ceiling of the firmware's own wind estimate. That
    # estimate moves once a second (the schedule task), the ceiling with it by up to 0.1 deg
    # in a step, and the ramp (0.5 deg/s) catches up within 0.2 s.
    p = dict(ParamStore().values)
    hold = (fw["t_s"] >= 60.0) & (fw["t_s"] <= 125.0)
    want = np.array([pitch_ceiling(p, w) for w in fw["wind_f"][hold]])
    off = np.degrees(np.abs(fw["sp_pitch"][hold] - want))
    assert off.max() < 0.1 and np.mean(off < 0.02) > 0.95, (off.max(), np.mean(off < 0.02))
    assert math.degrees(want.max()) < 7.5  # well below the 9 deg that departs
    # After it the operator's 9 deg is followed again, and the operator heard of both.
    assert math.degrees(fw["sp_pitch"][-1]) == pytest.approx(9.0, abs=0.2)
    texts = [m for _, _, m in r["firmware"]["events"]]
    limited = [m for m in texts if m.startswith("pitch limited to")]
    lifted = [m for m in texts if m.startswith("pitch limit lifted")]
    assert len(limited) == 1 and "deg kept" in limited[0], texts
    assert len(lifted) == 1, texts
    # Without the ceiling (ENV_PITCH_HW = ENV_PITCH_MAX) the same flight departed (past 45
    # deg of roll) on the plant before its gust physics (air-relative added mass, the
    # helium's inertia: issue 15); on today's plant it does not (3.9 deg), so this flight
    # no longer shows what the ceiling is for. The ceiling stays: the 6 h soaks lost the
    # shroud without it, and they have not yet been flown on this plant.
