"""The set-point reference feed-forward (``firmware.controller``, CTL_REF_FF; gains from
``tools/design/reference_feedforward.py``) on the default vehicle's designs at 8 m/s:

* the ramp map by hand on a two-state toy (a line and its lagged speed);
* the paper's design (whose Kp is not the reference's): at the equilibrium of a set-point
  10 m up (x0 + Nx dr) the law with Ka commands u0 + Nu dr, the integral has nothing to
  hold; without it the law pulls the shroud back;
* on the ramp's steady solution x0 + Nx r + Mx dr/dt the law with Kv commands its input,
  and the linear plant driven by that command moves exactly as the reference does
  (A (x - x0) + B (u - u0) = Nx dr/dt): the reference is one the plant can fly;
* Nx's altitude column is the static trims' own slope (central differences of
  ``plant_sim.trim.trim`` at 148 / 152 m in the same sheared wind: the linearisation
  against the nonlinear model);
* for the split LQ servo Ka is zero (its Kp already is Kx Nx + Nu);
* a held output's error is left out of the integral; with Ka and Kv zero the law is bit
  for bit the one without the term (float32).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware.controller import MultivariablePI
from plant_sim.trim import altitude_slope, trim
from plant_sim.vehicle import load_vehicle
from tools.design.control_design import design
from tools.design.envelope_design import split_lqi_design, steady_state_map
from tools.design.reference_feedforward import ramp_map, reference_gains

TR = trim(load_vehicle(), 8.0, 150.0, math.radians(10.0))
D = design(TR, outputs=("altitude", "pitch"))
NX, NU = steady_state_map(D.A, D.B, D.C)
MX, MU = ramp_map(D.A, D.B, D.C, NX)
KA, KV = (g[:, :2] for g in reference_gains(D, outputs=("altitude", "pitch")))


def _ctl(dtype=np.float64, feedforward=False):
    c = MultivariablePI(D.Kd, D.Kp, D.Ki, D.C, D.x0, D.u0, 0.01, speed_limit=50.0,
                        accel_limit=5000.0, dtype=dtype)  # fmt: skip
    if feedforward:
        c.set_reference_feedforward(KA, KV)
    return c


def test_ramp_map_by_hand():
    # x1' = x2 (line length), x2' = (u - x2) / tau (line speed), y = x1: a unit ramp needs
    # the speed at 1 and u = 1 (Mu), the length on the ramp (Mx1 = 0), Mx2 = 0 since
    # Nx = (1, 0) moves only x1 ... and x2 = 1 is in the ramp's *rate*, i.e. Nx r' = (1, 0)
    # = A Mx + B Mu = (Mx2, (Mu - Mx2) / tau): Mx2 = 1, Mu = 1.
    tau = 0.8
    a = [[0.0, 1.0], [0.0, -1.0 / tau]]
    b = [[0.0], [1.0 / tau]]
    c = [[1.0, 0.0]]
    nx, nu = steady_state_map(a, b, c)
    mx, mu = ramp_map(a, b, c, nx)
    np.testing.assert_allclose(nx.ravel(), [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(mx.ravel(), [0.0, 1.0], atol=1e-12)
    assert float(mu[0, 0]) == pytest.approx(1.0)


def test_the_equilibrium_of_a_new_altitude_needs_no_integral():
    dr = np.array([10.0, 0.0])
    x = D.x0 + NX @ dr
    c = _ctl(feedforward=True)
    c.step(x, D.y0 + dr)
    np.testing.assert_allclose(c.unconstrained, D.u0 + NU @ dr, atol=1e-9)
    bare = _ctl()
    bare.step(x, D.y0 + dr)
    assert np.max(np.abs(bare.unconstrained - D.u0 - NU @ dr)) > 0.05


def test_on_the_ramp_the_law_commands_what_keeps_the_plant_on_it():
    dr, rate = np.array([4.0, 0.01]), np.array([0.5, math.radians(0.5)])
    x = D.x0 + NX @ dr + MX @ rate
    c = _ctl(feedforward=True)
    c.step(x, D.y0 + dr, setpoint_rate=rate)
    u = c.unconstrained
    np.testing.assert_allclose(u, D.u0 + NU @ dr + MU @ rate, atol=1e-9)
    np.testing.assert_allclose(D.A @ (x - D.x0) + D.B @ (u - D.u0), NX @ rate, atol=1e-9)
    # the climb's offset: further downwind (x more negative) on longer lines than the trim
    assert MX[9, 0] < -5.0 and np.all(MX[12:15, 0] > 1.0)


def test_the_altitude_column_is_the_static_trims_slope():
    # the linear model's wind is fixed at its reference height (150 m), so the climb meets
    # the shear's stronger wind: the trims' slope taken the same way
    slope = altitude_slope(TR, reference_height=150.0)
    np.testing.assert_allclose(NX[:, 0], slope, rtol=0.01, atol=1e-4)


def test_the_split_servo_has_its_reference_in_kp():
    d = split_lqi_design(trim(load_vehicle(), 8.0, 150.0, math.radians(10.0)))
    ka, kv = reference_gains(d, outputs=("altitude", "pitch"))
    assert np.max(np.abs(ka)) < 1e-6 * np.max(np.abs(kv))
    ka, kv = reference_gains(d)  # the firmware's: altitude alone
    assert np.all(kv[:, 1:] == 0.0) and np.all(np.abs(kv[:, 0]) > 0.1)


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
        x = D.x0 + rng.normal(scale=0.1, size=D.x0.size)
        r = D.y0 + rng.normal(scale=0.5, size=2)
        ua = a.step(x, r)
        ub = b.step(x, r, setpoint_rate=rng.normal(size=2))
        assert ua.tobytes() == ub.tobytes()
