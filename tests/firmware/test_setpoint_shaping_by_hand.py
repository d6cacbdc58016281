"""The altitude set-point's speed- and acceleration-limited move (``firmware/
setpoint_shaping.py``) against hand results of constant-acceleration kinematics, and its
invariants: the speed never above its limit, the speed changing by at most a dt a period
(2 a dt in the period it lands), the set-point never past its target, and landing on it
at rest. Then on the real
FlightController: CTL_ALT_ACC 0 is the full-rate ramp as before, > 0 eases the climb in."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_resume_and_ramp_stay_within_reach import _ramp, fc  # noqa: F401 (the fixture)

from firmware.parameters import BY_NAME
from firmware.setpoint_shaping import shaped_step, shaping_at
from firmware.state_layout import ZD

DT = 0.01


def _fly(start, target, v, a, seconds, speed=0.0):
    """The set-point and its speed every period for ``seconds``."""
    h, s, hs, ss = start, speed, [], []
    for _ in range(round(seconds / DT)):
        move, s = shaped_step(h, s, target, v, a, DT)
        h += move
        hs.append(h)
        ss.append(s)
    return np.array(hs), np.array(ss)


def _arrival(hs, target):
    """Time (s) the set-point first lands on its target."""
    at = np.nonzero(hs == target)[0]
    assert at.size, "never landed on the target"
    return (at[0] + 1) * DT


def test_triangle_profile_takes_twice_the_root_of_distance_over_acceleration():
    # the speed limit never reached: accelerate half-way, decelerate half-way, T = 2 sqrt(d/a)
    hs, ss = _fly(150.0, 160.0, 5.0, 0.03, 60.0)
    assert _arrival(hs, 160.0) == pytest.approx(2.0 * math.sqrt(10.0 / 0.03), abs=0.2)  # 36.5 s
    assert ss.max() == pytest.approx(math.sqrt(0.03 * 10.0), rel=0.01)  # peak at mid-way


def test_trapezoid_profile_cruises_at_the_speed_limit():
    # T = d / v + v / a: 10 / 0.5 + 0.5 / 0.1 = 25 s
    hs, ss = _fly(150.0, 160.0, 0.5, 0.1, 40.0)
    assert _arrival(hs, 160.0) == pytest.approx(25.0, abs=0.2)
    assert ss.max() == pytest.approx(0.5)
    # 1/2 a t^2 after 2 s from rest: 0.2 m
    assert hs[round(2.0 / DT) - 1] - 150.0 == pytest.approx(0.5 * 0.1 * 2.0**2, abs=0.002)


@pytest.mark.parametrize(("target", "v", "a"), [(160.0, 0.5, 0.03), (140.0, 1.0, 0.2),
                                                 (150.004, 0.5, 0.03)])  # fmt: skip
def test_limits_hold_and_it_lands_at_rest_without_overshoot(target, v, a):
    hs, ss = _fly(150.0, target, v, a, 60.0)
    assert np.abs(ss).max() <= v + 1e-12
    change = np.abs(np.diff(np.r_[0.0, ss]))
    landed = np.nonzero(ss == 0.0)[0][0]  # the period it lands: sheds at most 2 a dt
    assert change[:landed].max() <= a * DT * (1 + 1e-9)
    assert change[landed] <= 2 * a * DT * (1 + 1e-9)
    past = (hs - target) * np.sign(target - 150.0)
    assert past.max() <= 0.0  # never past the target
    assert hs[-1] == target and ss[-1] == 0.0


def test_a_target_moved_back_mid_climb_is_reached_after_slowing_at_a():
    hs, ss = _fly(150.0, 160.0, 0.5, 0.05, 10.0)  # climbing at 0.5 m/s by now
    h, s = hs[-1], ss[-1]
    hs2, ss2 = _fly(h, 152.0, 0.5, 0.05, 60.0, speed=s)
    change = np.abs(np.diff(np.r_[s, ss2]))
    landed = np.nonzero(ss2 == 0.0)[0][0]  # at rest on the new target
    assert change[:landed].max() <= 0.05 * DT * (1 + 1e-9)
    assert change[landed] <= 2 * 0.05 * DT * (1 + 1e-9)
    assert hs2.max() == pytest.approx(h + s**2 / (2 * 0.05), abs=0.01)  # stops in s^2 / 2a
    assert hs2[-1] == 152.0 and ss2[-1] == 0.0


def test_firmware_without_an_acceleration_limit_ramps_at_full_rate_from_the_first_period(fc):  # noqa: F811
    assert fc.p["CTL_ALT_ACC"] == 0.0
    fc.p.set("CTL_ALT_LEASH", 0.0)
    fc.x_est[ZD] = -150.0
    fc.setpoint = [150.0, math.radians(6.0), 0.0]
    fc.target = (160.0, math.radians(6.0), 0.0)
    _ramp(fc, 0.01)
    assert fc.setpoint_rate[0] == pytest.approx(fc.p["CTL_ALT_RAMP"])


def test_firmware_eases_the_climb_in_and_lands_on_the_target(fc):  # noqa: F811
    fc.p.set("CTL_ALT_LEASH", 0.0)
    assert fc.p.set("CTL_ALT_ACC", 0.03) is None
    fc.x_est[ZD] = -150.0
    fc.setpoint = [150.0, math.radians(6.0), 0.0]
    fc.target = (160.0, math.radians(6.0), 0.0)
    rates = []
    for _ in range(round(40.0 / fc.dt)):
        fc._ramp_setpoint()
        rates.append(fc.setpoint_rate[0])
    assert rates[0] == pytest.approx(0.03 * fc.dt)  # a dt, not the full 0.5 m/s
    assert np.abs(np.diff(rates)).max() <= 2 * 0.03 * fc.dt * 1.000001
    # the rate is move / dt: the landing period's move is what was left
    assert np.abs(np.diff(rates))[: rates.index(0.0) - 2].max() <= 0.03 * fc.dt * 1.000001
    assert max(rates) <= fc.p["CTL_ALT_RAMP"]
    assert fc.setpoint[0] == 160.0 and rates[-1] == 0.0
    # a bad value is refused, naming the parameter, and not applied
    assert "CTL_ALT_ACC" in fc.p.set("CTL_ALT_ACC", -1.0)
    assert fc.p["CTL_ALT_ACC"] == 0.03


# The shaping scheduled on the wind (CTL_ALT_ACC_HW, CTL_ATT_RAMP_HW over CTL_HW_FROM-FULL)
SCHEDULE = {"CTL_ALT_ACC": 0.0, "CTL_ATT_RAMP": 1.0, "CTL_ALT_ACC_HW": 0.15,
            "CTL_ATT_RAMP_HW": 0.75, "CTL_HW_FROM": 12.5, "CTL_HW_FULL": 15.0}  # fmt: skip


@pytest.mark.parametrize(
    "wind, acc, ramp",
    [
        (None, 0.0, 1.0),  # no wind reading yet: the low-wind values
        (4.0, 0.0, 1.0),
        (12.5, 0.0, 1.0),
        (13.0, 0.03, 0.95),  # a fifth of the way: 0.15 / 5, 1 - 0.25 / 5
        (15.0, 0.15, 0.75),
        (25.0, 0.15, 0.75),
    ],
)
def test_shaping_by_hand_over_the_wind(wind, acc, ramp):
    assert shaping_at(SCHEDULE, wind) == pytest.approx((acc, ramp), abs=1e-15)


def test_shaping_unscheduled_by_default_is_the_low_wind_values_at_every_wind():
    p = {name: float(BY_NAME[name].default) for name in SCHEDULE}
    assert p["CTL_ALT_ACC_HW"] < 0 and p["CTL_ATT_RAMP_HW"] < 0
    for wind in (None, 4.0, 14.0, 30.0):
        assert shaping_at(p, wind) == (p["CTL_ALT_ACC"], p["CTL_ATT_RAMP"])
    # one of the two scheduled, the other kept
    assert shaping_at({**p, "CTL_ATT_RAMP_HW": 2.0}, 30.0) == (p["CTL_ALT_ACC"], 2.0)


def test_firmware_follows_the_shaping_schedule_as_the_wind_changes(fc):  # noqa: F811
    fc.p.set("CTL_ALT_LEASH", 0.0)
    for name, v in SCHEDULE.items():
        assert fc.p.set(name, v) is None
    fc.x_est[ZD] = -150.0
    fc.setpoint = [150.0, math.radians(6.0), 0.0]
    fc.target = (160.0, math.radians(6.5), 0.0)  # under the pitch ceiling at 16 m/s
    fc.wind_f = 8.0  # low wind: full-rate climb, 1 deg/s
    _ramp(fc, 0.01)
    assert fc.setpoint_rate[0] == pytest.approx(fc.p["CTL_ALT_RAMP"])
    assert math.degrees(fc.setpoint_rate[1]) == pytest.approx(1.0)
    fc.wind_f = 16.0  # high wind mid-climb: the speed sheds at 0.15 m/s^2 a period at most
    _ramp(fc, 0.01)
    assert math.degrees(fc.setpoint_rate[1]) == pytest.approx(0.75)
    assert fc.p["CTL_ALT_RAMP"] - fc.setpoint_rate[0] <= 0.15 * fc.dt * 1.000001
    # a bad value is refused, naming the parameter, and not applied
    assert "CTL_ALT_ACC_HW" in fc.p.set("CTL_ALT_ACC_HW", 9.0)
    assert fc.p["CTL_ALT_ACC_HW"] == 0.15
