"""The roll response's zero (:func:`roll_static_zero`), checked two independent ways:

* on a hand system, G(s) = (s - z0) / ((s + 1)(s + 2)) in companion form, the routine's
  zero is z0, whatever the sign of z0;
* on bat35 at 4 m/s, where the split schedule leaves the roll integral out because the
  roll response reverses at about 9.2 deg: the static gain C (sI - A)^-1 B at s -> 0,
  solved directly on the lateral block, changes sign across the reversal pitch the check
  reports (a zero crossing the origin is the static gain crossing zero), and does not at
  15 m/s, where the check keeps the integral.
"""

import math

import numpy as np
import pytest

from plant_sim.trim import trim
from plant_sim.vehicle import load_vehicle
from tools.design.envelope_design import (
    ROLL_ZERO_MIN,
    mode_transform,
    roll_integral_check,
    roll_static_zero,
)
from tools.design.linearise import linearise


class _HandModel:
    """A LinearModel stand-in with the lateral block of a hand system and an empty
    longitudinal one: roll_static_zero reads only A, B, C, state names and output rows."""

    def __init__(self, z0):
        names = ["u", "w", "q", "theta", "x", "z", "lu_fore", "s_fore", "lu_aft_stbd",
                 "lu_aft_port", "s_aft_stbd", "s_aft_port",
                 "v", "p", "r", "phi", "psi", "y"]  # fmt: skip
        self.state_names = tuple(names)
        t, tu, _, anti = mode_transform(names)
        n = len(names)
        az = -np.eye(n)  # every other mode stable, uncoupled
        bz = np.zeros((n, 3))
        cz = np.zeros((1, n))
        i, j = anti[0], anti[1]  # a companion pair: x1' = x2, x2' = -2 x1 - 3 x2 + u
        az[i, i], az[i, j], az[j, i], az[j, j] = 0.0, 1.0, -2.0, -3.0
        bz[j, 2] = 1.0
        cz[0, i], cz[0, j] = -z0, 1.0
        self.A = t.T @ az @ t
        self.B = t.T @ bz @ tu
        self._c = cz @ t

    @property
    def C(self):
        return self._c

    def output_rows(self, outputs):
        assert tuple(outputs) == ("roll",)
        return [0]


@pytest.mark.parametrize("z0", [0.05, -0.3, 0.002])
def test_zero_of_a_hand_system(z0):
    assert roll_static_zero(_HandModel(z0)) == pytest.approx(z0, rel=1e-9, abs=1e-12)


def _static_roll_gain(vehicle, wind, pitch_deg, s=1e-5):
    lin = linearise(trim(vehicle, wind, 150.0, math.radians(pitch_deg)))
    t, tu, _, anti = mode_transform(lin.state_names)
    a = (t @ lin.A @ t.T)[np.ix_(anti, anti)]
    b = (t @ lin.B @ tu.T)[np.ix_(anti, [2])]
    c = (lin.C[lin.output_rows(("roll",))] @ t.T)[:, anti]
    return float((c @ np.linalg.solve(s * np.eye(len(a)) - a, b))[0, 0])


def test_reversal_at_4_mps_is_a_sign_change_of_the_static_gain():
    veh = load_vehicle()
    check = roll_integral_check(veh, 4.0, 150.0, (5.0, 10.0))
    assert not check["keep"]
    rev = check["reversal_deg"]
    assert 8.0 < rev < 10.0, check
    below, above = _static_roll_gain(veh, 4.0, rev - 0.3), _static_roll_gain(veh, 4.0, rev + 0.3)
    assert np.sign(below) != np.sign(above), (below, above)


def test_no_reversal_at_15_mps_and_the_integral_is_kept():
    veh = load_vehicle()
    check = roll_integral_check(veh, 15.0, 150.0, (5.0, 10.0))
    assert check["keep"] and check["reversal_deg"] is None
    assert check["zero_min_per_s"] >= ROLL_ZERO_MIN
    gains = [_static_roll_gain(veh, 15.0, p) for p in (5.0, 7.5, 10.0)]
    assert len({np.sign(g) for g in gains}) == 1, gains
