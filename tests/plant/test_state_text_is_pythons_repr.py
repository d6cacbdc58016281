"""The compiled shortest-float text of ``truth.csv``'s states (``plant_sim.float_text``:
Ryu, laid out as CPython's ``repr``) against ``repr`` itself, byte for byte: random bit
patterns over every exponent (subnormals, NaNs and infinities among them), every power of
two and of ten and their neighbours, integers, short decimals (Ryu's trailing-zero
paths), the boundaries of ``repr``'s exponent notation; and a truth row written with it
is the row ``TRUTH_ROW`` (all ``%r``) writes."""

from __future__ import annotations

import numpy as np

from plant_sim.float_text import reprs
from plant_sim.hil_plant import TRUTH_ROW, TRUTH_ROW_AROUND


def _check(values) -> int:
    values = np.asarray(values, dtype=np.float64).ravel()
    got = reprs(values.reshape(-1, 1))
    want = [repr(v) for v in values.tolist()]
    bad = [(w, g) for g, w in zip(got, want, strict=True) if g != w]
    assert not bad, bad[:10]
    return len(values)


def test_random_bit_patterns_are_repr():
    rng = np.random.default_rng(14)
    assert _check(np.frombuffer(rng.bytes(8 * 300_000), dtype=np.float64)) == 300_000


def test_powers_of_two_and_ten_and_their_neighbours_are_repr():
    twos = [2.0**e for e in range(-1074, 1024)]
    tens = [10.0**e for e in range(-323, 309)]
    values = [*twos, *tens]
    near = [np.nextafter(v, 0.0) for v in values] + [np.nextafter(v, np.inf) for v in values]
    _check([*values, *near, *(-v for v in values)])


def test_integers_short_decimals_and_the_layout_boundaries_are_repr():
    rng = np.random.default_rng(15)
    places = rng.integers(0, 13, 200_000)
    short = np.round(rng.normal(0, 100, 200_000) * 10.0**places) / 10.0**places
    big = rng.integers(-(2**53), 2**53, 50_000).astype(np.float64)
    scaled = big * 10.0 ** rng.integers(-30, 30, 50_000)
    edges = [1e16, 9999999999999998.0, 1e16 + 2.0, 1.5e16, 0.0001, 0.00009999999999999999,
             1e-05, 0.001, 123456789012345678.0, 5e-324, 1.7976931348623157e308,
             2.2250738585072014e-308, 0.1, 0.2 + 0.1, 1 / 3, 100.0, 1e22, 1e23]  # fmt: skip
    _check([*short, *big, *scaled, *edges, *range(-3000, 3000)])


def test_zeros_infinities_and_nan_are_repr():
    _check([0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan])


def test_a_truth_row_is_truth_row_of_reprs():
    rng = np.random.default_rng(16)
    states = rng.normal(0, 50, (100, 18)) * 10.0 ** rng.integers(-8, 8, (100, 18))
    states[3, 4], states[7, :3] = np.nan, (0.0, -0.0, np.inf)
    rest = rng.normal(0, 1000, (100, 7))
    for t, x, r, s in zip(np.arange(100) * 0.01, states, rest, reprs(states), strict=True):
        row = (t, *x.tolist(), *r.tolist())
        assert TRUTH_ROW_AROUND % (t, s, *r.tolist()) == TRUTH_ROW % row
