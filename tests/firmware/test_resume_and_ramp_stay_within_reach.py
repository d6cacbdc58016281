"""Where the set-point ramp restarts after a lock, and how far it may run ahead, on the
real FlightController with the session's schedule:

* after a lock in a gust the ramp restarts from the measured outputs clamped to what the
  firmware accepts as a set-point (pitch under the wind's ceiling: 9 deg at 13.2 m/s by
  hand, ENV 15 -> 5 deg over 6 -> 18 m/s; roll level where roll set-points are off),
  not from a 25 deg, 17 deg upset (which the ramp would then hold);
* the altitude ramp waits while the vehicle lags it by more than CTL_ALT_LEASH, with one
  notice, and moves on as soon as the vehicle is within the leash; CTL_ALT_LEASH 0
  leaves the ramp as it was.
"""

from __future__ import annotations

import itertools
import math

import can
import pytest
from rig_files import DATA, session_params

from firmware.flight_controller import TRACK, FlightController
from firmware.parameters import read_parm
from firmware.state_layout import PHI, THETA, ZD
from tools.rig.closed_loop import firmware_params

SCENARIO = DATA / "quantised_steps.toml"
_channels = itertools.count()


@pytest.fixture()
def fc(tmp_path_factory):
    gains, rig = session_params(tmp_path_factory, SCENARIO)
    values = {**read_parm(gains), **read_parm(rig), "CTL_ENABLE_ROLL": 0.0}
    bus = can.Bus(interface="virtual", channel=f"reach-{next(_channels)}")
    f = FlightController(firmware_params(values, 100.0), bus, autostart=False)
    f.armed, f.mode = True, TRACK  # armed as arm() leaves it (no sensors on this bus)
    f.wind_f = 13.2
    f.ctl.set_gains(*f.schedule.at(13.2))
    yield f
    bus.shutdown()


def test_resume_after_a_lock_restarts_inside_the_envelope(fc):
    fc.x_est[ZD], fc.x_est[THETA], fc.x_est[PHI] = -131.0, math.radians(25.0), math.radians(17.0)
    fc.setpoint = [133.0, math.radians(6.2), 0.0]
    fc.resume_after_failsafe(from_measured=True)
    alt, pitch, roll = fc.setpoint
    assert alt == pytest.approx(131.0)
    assert math.degrees(pitch) == pytest.approx(15.0 - 10.0 * (13.2 - 6.0) / 12.0)  # 9.0
    assert roll == 0.0
    # within the envelope the measured outputs are kept as they are
    fc.x_est[THETA], fc.x_est[PHI] = math.radians(7.0), math.radians(0.2)
    fc.resume_after_failsafe(from_measured=True)
    assert math.degrees(fc.setpoint[1]) == pytest.approx(7.0) and fc.setpoint[2] == 0.0


def _ramp(fc, seconds):
    for _ in range(round(seconds / fc.dt)):
        fc._ramp_setpoint()


def test_altitude_ramp_waits_for_a_vehicle_beyond_the_leash(fc):
    leash = fc.p["CTL_ALT_LEASH"]
    fc.x_est[ZD], fc.x_est[THETA] = -150.0, math.radians(6.0)
    fc.setpoint = [150.0, math.radians(6.0), 0.0]
    fc.target = (170.0, math.radians(6.0), 0.0)
    _ramp(fc, 30.0)  # the vehicle does not climb at all
    assert fc.setpoint[0] == pytest.approx(150.0 + leash, abs=fc.p["CTL_ALT_RAMP"] * fc.dt)
    assert fc.setpoint_rate[0] == 0.0
    notices = [e for e in fc.counters.events if "altitude ramp waits" in e[2]]
    assert len(notices) == 1
    # The lag hovering about the leash (turbulence): one notice, not one a crossing.
    for k in range(200):
        fc.x_est[ZD] = -(fc.setpoint[0] - leash + (0.1 if k % 2 else -0.1))
        fc._ramp_setpoint()
    assert len([e for e in fc.counters.events if "altitude ramp waits" in e[2]]) == 1
    fc.x_est[ZD] = -(fc.setpoint[0] - 1.0)  # the vehicle catches up: the ramp moves on
    before = fc.setpoint[0]
    _ramp(fc, 1.0)
    assert fc.setpoint[0] == pytest.approx(before + fc.p["CTL_ALT_RAMP"] * 1.0)


def test_leash_off_ramps_away_as_before(fc):
    fc.p.set("CTL_ALT_LEASH", 0.0)
    fc.x_est[ZD] = -150.0
    fc.setpoint = [150.0, math.radians(6.0), 0.0]
    fc.target = (170.0, math.radians(6.0), 0.0)
    _ramp(fc, 30.0)
    assert fc.setpoint[0] == pytest.approx(165.0)
