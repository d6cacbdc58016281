"""The lateral gust's H2 response (tools.design.multi_model) against hand results: the Dryden
filter's spectrum and variance by the MIL-F-8785C formula, a scalar loop's RMS by the
frequency-domain integral, and the gust's inputs by the model's symmetry."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from plant_sim.trim import trim
from tools.design import multi_model as mm
from tools.design.envelope_design import mode_transform
from tools.design.linearise import linearise


def _response(a, b, c, s):
    return (c @ np.linalg.solve(s * np.eye(len(a)) - a, b)).item()


@pytest.mark.parametrize("tau", [0.5, 3.0, 20.0])
def test_dryden_filter_spectrum_and_variance_by_hand(tau):
    a_g, b_g, c_g = mm.lateral_gust_filter(tau)
    for omega in (0.0, 0.1 / tau, 1.0 / tau, 7.0 / tau):
        g2 = abs(_response(a_g, b_g, c_g, 1j * omega)) ** 2
        x2 = (tau * omega) ** 2
        # MIL-F-8785C: Phi = sigma^2 tau / pi (1 + 3 x^2) / (1 + x^2)^2, one-sided; unit
        # white noise through G gives the one-sided spectrum |G|^2 / pi
        assert g2 / math.pi == pytest.approx(tau / math.pi * (1 + 3 * x2) / (1 + x2) ** 2, rel=1e-9)
    from scipy.linalg import solve_continuous_lyapunov

    p = solve_continuous_lyapunov(a_g, -b_g @ b_g.T)
    assert (c_g @ p @ c_g.T).item() == pytest.approx(1.0, rel=1e-9)  # unit intensity


def test_scalar_loop_rms_by_the_frequency_integral():
    """x' = -a x + b v + d v', v the Dryden gust: the RMS of x is
    sqrt(1/pi int_0^inf |(b + d j w) / (j w + a)|^2 |G(j w)|^2 dw)."""
    a, b, d, tau = 0.7, 0.4, 0.9, 2.5
    a_g, b_g, c_g = mm.lateral_gust_filter(tau)

    def integrand(w):
        t = (b + d * 1j * w) / (1j * w + a) * _response(a_g, b_g, c_g, 1j * w)
        return abs(t) ** 2

    by_hand = math.sqrt(quad(integrand, 0.0, np.inf, limit=400)[0] / math.pi)
    rms = mm.gust_roll_rms(np.array([[-a]]), np.array([b]), np.array([d]), np.array([1.0]), tau)
    assert rms == pytest.approx(by_hand, rel=1e-6)


def test_a_growing_loop_has_no_finite_rms():
    assert mm.gust_roll_rms(np.array([[0.1]]), np.ones(1), np.zeros(1), np.ones(1), 1.0) == math.inf


def test_filter_refuses_a_time_constant_not_positive():
    with pytest.raises(ValueError, match="tau"):
        mm.lateral_gust_filter(0.0)


def test_cross_gust_drives_only_the_lateral_motion(vehicle):
    """At a trim of the symmetric vehicle at zero roll, a gust across the wind moves the
    antisymmetric states alone (the split design's premise), and its rate (the added mass's
    fluid-acceleration force) enters too."""
    tr = trim(vehicle, 10.0, 150.0, math.radians(7.0))
    lin = linearise(tr)
    b_v, b_vdot = mm.lateral_gust_inputs(tr)
    t, _, sym, anti = mode_transform(lin.state_names)
    for vec in (b_v, b_vdot):
        z = t @ vec
        assert np.max(np.abs(z[sym])) < 1e-6 * np.max(np.abs(z[anti]))
    assert np.max(np.abs(t @ b_vdot)) > 0.0
