"""The split (patents' structure) LQ servo: its coordinates, its decoupling, its decay and
its noise budget, checked against independent calculations.

* The state and input transforms are orthonormal (T T' = I), and the linearised plant of a
  symmetric vehicle at zero roll has no coupling between the symmetric and lateral
  coordinates (its cross blocks vanish): the invariant the split relies on.
* Every closed-loop eigenvalue of the firmware's discrete loop (integrals included) lies
  inside the circle of the smaller prescribed decay; each winch's sensor-noise command
  (by hand: the root sum of squares of gain x sensor sigma) is within the budget.
* The gains are mirror-symmetric: the aft-starboard and aft-port rows agree on the
  symmetric states and are opposite on the lateral ones.
* A schedule over wind and pitch decays at >= 0.02 /s at its layers and half-way between
  them (the firmware's interpolated gains on the plant linearised there).
* Bad input: an unknown design name, a feed-forward fraction outside 0..1.
"""

import math

import numpy as np
import pytest

from plant_sim.trim import trim
from tools.design.control_design import DesignError
from tools.design.envelope_design import (
    ANTISYMMETRIC_STATES,
    build_envelope_schedule,
    command_noise,
    mode_transform,
    schedule_decays,
    split_lqi_design,
)
from tools.design.linearise import linearise
from tools.design.schedule_builder import schedule_params


@pytest.fixture(scope="module")
def point(vehicle):
    tr = trim(vehicle, 12.5, 150.0, math.radians(5.0))
    lin = linearise(tr)
    return tr, lin, split_lqi_design(tr, lin=lin, alpha=0.04)


def test_transform_orthonormal_and_plant_decoupled(point):
    _, lin, _ = point
    t, tu, sym, anti = mode_transform(lin.state_names)
    np.testing.assert_allclose(t @ t.T, np.eye(18), atol=1e-15)
    np.testing.assert_allclose(tu @ tu.T, np.eye(3), atol=1e-15)
    a = t @ lin.A @ t.T
    b = t @ lin.B @ tu.T
    scale = np.abs(a).max()
    assert np.abs(a[np.ix_(sym, anti)]).max() < 1e-6 * scale
    assert np.abs(a[np.ix_(anti, sym)]).max() < 1e-6 * scale
    assert np.abs(b[np.ix_(sym, [2])]).max() < 1e-6 * np.abs(b).max()
    assert np.abs(b[np.ix_(anti, [0, 1])]).max() < 1e-6 * np.abs(b).max()


def test_decay_noise_and_mirror_symmetry(point):
    _, lin, d = point
    rate = min(d.extra["alpha"], d.extra["lateral_alpha"])
    assert np.max(np.abs(d.eig_closed_discrete)) <= math.exp(-rate * d.dt) + 1e-12
    kx = d.extra["Kx"]
    names = list(lin.state_names)
    sig = {"u": 0.02, "v": 0.02, "w": 0.02, "x": 0.02, "y": 0.02, "z": 0.02,
           **{s: math.radians(0.05) for s in "pqr"},
           **{s: math.radians(0.02) for s in ("phi", "theta", "psi")}}  # fmt: skip
    hand = [math.sqrt(sum((kx[i, j] * sig.get(n, 0.0)) ** 2 for j, n in enumerate(names)))
            for i in range(3)]  # fmt: skip
    np.testing.assert_allclose(command_noise(kx, names), hand, rtol=1e-12)
    # each loop's noise is within 0.03 m/s; an aft winch carries both loops' (<= sqrt 2 x)
    assert hand[0] <= 0.03 * 1.0001
    assert max(hand[1:]) <= 0.03 * math.sqrt(2) * 1.0001
    lat = {names.index(s) for s in ANTISYMMETRIC_STATES}
    mirror = {names.index("lu_aft_stbd"): names.index("lu_aft_port"),
              names.index("s_aft_stbd"): names.index("s_aft_port")}  # fmt: skip
    mirror.update({v: k for k, v in mirror.items()})
    for j in range(18):
        jm = mirror.get(j, j)
        sign = -1.0 if j in lat else 1.0
        assert kx[1, j] == pytest.approx(sign * kx[2, jm], rel=1e-6, abs=1e-9 * np.abs(kx).max())


def test_schedule_over_wind_and_pitch_decays(vehicle):
    """Every layer point and every pitch half-way between layers decays at >= 0.02 /s,
    with the firmware's interpolated gains on the plant linearised there. At 4 m/s (where
    the roll response reverses inside the layers' 5-10 deg) the roll integral is out of
    every layer, so no blend halves it; at 15 m/s too, since blended in from 4 m/s it
    would not decay half-way; at 17.5 m/s (``roll_out_from`` moved up, so that the rule
    of the high winds does not decide) it is in every layer; with the default it is out
    from 17.5 m/s, as in the paper's schedule."""
    s = build_envelope_schedule(vehicle, [4.0, 15.0, 17.5], "lqi-split", roll_out_from=30.0)
    assert sorted({round(math.degrees(d.pitch), 3) for d in s}) == [5.0, 7.5, 10.0]
    dec = schedule_decays(s, vehicle)
    for w, e in dec.items():
        assert len(e["points"]) == 5  # three layers, two half-way pitches
        assert e["decay_per_s"] >= 0.02, (w, e)
    for d in s:
        has_roll = "roll" in d.output_names
        assert has_roll == (d.wind_speed >= 17.5), (d.wind_speed, d.output_names)
        params = schedule_params([d])
        ki_roll = [params[f"SCH0_KI{i}_2"] for i in range(3)]
        assert (max(map(abs, ki_roll)) > 0) == has_roll
    default = build_envelope_schedule(vehicle, [17.5], "lqi-split")
    assert all("roll" not in d.output_names for d in default)
    assert all(d.extra["roll_left_out"]["wind_from_mps"] == 17.5 for d in default)


def test_bad_input(vehicle, point):
    tr, lin, _ = point
    with pytest.raises(DesignError, match="unknown design"):
        build_envelope_schedule(vehicle, [8.0], "lqr-magic")
    with pytest.raises(DesignError, match="wind_ff"):
        split_lqi_design(tr, lin=lin, wind_ff=2.0)
