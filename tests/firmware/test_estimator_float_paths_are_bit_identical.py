"""The estimator's per-tick shortcuts give the bits of the numpy expressions they replaced:
the attitude reference's innovation and correction on Python floats
(``_attitude_correct``) against ``_attitude_innovation`` and ``value += diff * gain``; the
attitude propagation (eqs. 1-3) against its numpy-scalar form; and the per-tick constants
are made again when a parameter changes (``ParamStore.version``)."""

import math

import numpy as np

from firmware.estimator import Estimator, _attitude_correct, _attitude_innovation
from firmware.parameters import ParamStore


def test_attitude_correct_is_innovation_then_correction():
    rng = np.random.default_rng(14)
    for _ in range(2000):
        measured = rng.normal(0.0, 1.0, 3) * [0.5, 0.5, 4.0]
        ref = measured + rng.normal(0.0, 0.05, 3) * [1.0, 1.0, 40.0]
        gain = float(rng.uniform(0.0, 1.0))
        hold = bool(rng.integers(2))
        want = ref.copy()
        size, diff = _attitude_innovation(measured, want)
        if not hold:
            want += diff * gain
        got = ref.copy()
        assert _attitude_correct(got, measured, gain, hold) == size
        assert got.tobytes() == want.tobytes()


def test_attitude_propagation_is_the_numpy_scalar_form():
    rng = np.random.default_rng(15)
    est = Estimator(ParamStore())
    for _ in range(2000):
        att = rng.normal(0.0, 0.6, 3)
        est.rate[:] = rng.normal(0.0, 0.3, 3)
        dt = float(rng.uniform(0.001, 0.1))
        want = att.copy()
        phi, theta = want[0], want[1]  # numpy scalars, as before
        p, q, r = est.rate
        want[0] += dt * (p + (q * math.sin(phi) + r * math.cos(phi)) * math.tan(theta))
        want[1] += dt * (q * math.cos(phi) - r * math.sin(phi))
        want[2] += dt * (q * math.sin(phi) + r * math.cos(phi)) / math.cos(theta)
        got = att.copy()
        est._propagate(got, dt)
        assert got.tobytes() == want.tobytes()


def test_tick_constants_follow_a_parameter_change():
    store = ParamStore()
    est = Estimator(store)
    first = est._tick_constants(0.01)
    assert est._tick_constants(0.01) is first  # cached
    store.set("EST_ALT_TC", store["EST_ALT_TC"] * 2)
    again = est._tick_constants(0.01)
    assert again is not first and again[2] == store["EST_ALT_TC"]
    assert est._tick_constants(0.02)[1] == min(1.0, 0.02 / store["FS_REF_TC"])


def test_position_filter_step_is_the_numpy_correction():
    """The horizontal position's complementary-filter step, written out on floats in
    ``Estimator.update``, against :meth:`ComplementaryFilter.correct` on the arrays."""
    from firmware.filters import ComplementaryFilter

    rng = np.random.default_rng(16)
    est = Estimator(ParamStore())
    for _ in range(2000):
        v, r = rng.normal(0.0, 100.0, 2), rng.normal(0.0, 3.0, 3)
        m, dt, tc = v + rng.normal(0.0, 0.1, 2), 0.01, float(rng.uniform(0.1, 10.0))
        f = ComplementaryFilter()
        f.value = v.copy()
        f.correct(dt, r[:2], m, tc)
        est.pos_filter.value = v.copy()
        est.v_ned[:], est.pos_ne[:] = r, m
        w = est.pos_filter.value
        v0, v1 = w.tolist()
        r0, r1, _ = est.v_ned.tolist()
        m0, m1 = est.pos_ne.tolist()
        w[0] = v0 + dt * (r0 + (m0 - v0) / tc)  # the lines of Estimator.update
        w[1] = v1 + dt * (r1 + (m1 - v1) / tc)
        assert w.tobytes() == f.value.tobytes()
