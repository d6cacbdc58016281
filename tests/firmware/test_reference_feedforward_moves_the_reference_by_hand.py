"""The set-point reference feed-forward (``firmware.controller``, CTL_REF_FF) by hand, on
the default vehicle's design at 8 m/s and 10 deg:

* at the trim of a set-point 10 m above the design's (x0 + X_h dh, X_h from the trims
  at 148 and 152 m) the law with the feed-forward commands the trim's u0: the moved
  reference is an equilibrium, the integral has nothing to hold; without it the law
  pulls the shroud back down;
* climbing at dh/dt on that reference (the lines and their speed states paying out at
  X_h,l dh/dt, the body moving at R^T (X_h,x, 0, -1) dh/dt, R from the plant's own
  rotation) it commands the climb's line speeds X_h,l dh/dt and nothing else; pitching up
  at dtheta/dt along the trims of 9 and 11 deg (q = dtheta/dt, the lines at X_th,l
  dtheta/dt) likewise;
* a held output's error is left out of the integral, the others' kept;
* with Ka and Kv zero the law is bit for bit the one without the term (float32).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware import state_layout as sl
from firmware.controller import MultivariablePI, reference_feedforward_gains
from plant_sim.dynamics import rotation_body_to_ned
from plant_sim.trim import altitude_slope, trim
from plant_sim.vehicle import load_vehicle
from tools.design.control_design import design

VEH = load_vehicle()
TR = trim(VEH, 8.0, 150.0, math.radians(10.0))
D = design(TR, outputs=("altitude", "pitch"))
XH = altitude_slope(TR)
XTH = (trim(VEH, 8.0, 150.0, math.radians(11.0)).state
       - trim(VEH, 8.0, 150.0, math.radians(9.0)).state) / math.radians(2.0)  # fmt: skip
SLOPES = np.column_stack([XH, XTH])


def _ctl(dtype=np.float64):
    return MultivariablePI(D.Kd, D.Kp, D.Ki, D.C, D.x0, D.u0, 0.01, speed_limit=50.0,
                           accel_limit=5000.0, dtype=dtype)  # fmt: skip


def _with_feedforward(dtype=np.float64):
    c = _ctl(dtype)
    c.set_reference_feedforward(*reference_feedforward_gains(D.Kd, D.x0, SLOPES, 1.0, sl))
    return c


def _moving(slope, rate):
    """The state rates of the reference moving along ``slope`` at ``rate``, by hand."""
    rot = np.asarray(rotation_body_to_ned(*D.x0[sl.ATTITUDE]))
    x_rate = np.zeros(sl.N_STATE)
    x_rate[sl.LINE_SPEEDS] = slope[sl.LINE_LENGTHS]
    x_rate[sl.VEL_BODY] = rot.T @ slope[sl.XN : sl.ZD + 1]
    x_rate[sl.Q] = slope[sl.THETA]  # level, no yaw: q is the pitch rate
    return x_rate * rate


def test_the_trim_of_the_new_altitude_is_an_equilibrium_of_the_law():
    dh = 10.0
    x = D.x0 + XH * dh
    r = D.y0 + np.array([dh, 0.0])
    c = _with_feedforward()
    c.step(x, r)
    np.testing.assert_allclose(c.unconstrained, D.u0, atol=1e-9)
    bare = _ctl()
    bare.step(x, r)
    assert np.max(np.abs(bare.unconstrained - D.u0)) > 0.05  # pulled back toward 150 m


def test_climbing_and_pitching_on_the_ramp_command_the_lines_speeds():
    dh, rate = 4.0, 0.5
    x = D.x0 + XH * dh + _moving(XH, rate)
    c = _with_feedforward()
    c.step(x, D.y0 + np.array([dh, 0.0]), setpoint_rate=[rate, 0.0])
    np.testing.assert_allclose(c.unconstrained, D.u0 + XH[sl.LINE_LENGTHS] * rate, atol=1e-9)
    q = math.radians(0.5)
    x = D.x0 + _moving(XTH, q)
    c.step(x, D.y0, setpoint_rate=[0.0, q])
    np.testing.assert_allclose(c.unconstrained, D.u0 + XTH[sl.LINE_LENGTHS] * q, atol=1e-9)
    assert np.ptp(XTH[sl.LINE_LENGTHS]) > 0.5  # the fore line moves against the aft


def test_a_held_output_is_left_out_of_the_integral():
    c = _ctl()
    c.hold_integral(0, True)
    c.step(D.x0, D.y0 + np.array([2.0, 0.01]))
    assert c.integral[0] == 0.0 and c.integral[1] == pytest.approx(0.01 * 0.01, rel=1e-9)
    c.hold_integral(0, False)
    c.step(D.x0, D.y0 + np.array([2.0, 0.01]))
    assert c.integral[0] == pytest.approx(2.0 * 0.01, rel=1e-9)


def test_zero_gains_leave_the_law_bit_identical_in_float32():
    rng = np.random.default_rng(3)
    a, b = _ctl(np.float32), _ctl(np.float32)
    b.set_reference_feedforward(np.zeros((3, 2)), np.zeros((3, 2)))
    for _ in range(50):
        x = D.x0 + rng.normal(scale=0.1, size=sl.N_STATE)
        r = D.y0 + rng.normal(scale=0.5, size=2)
        ua = a.step(x, r)
        ub = b.step(x, r, setpoint_rate=rng.normal(size=2))
        assert ua.tobytes() == ub.tobytes()
