"""The compiled fixed-point text of ``firmware_log.csv`` (``firmware.log_text``) is
Python's ``%``-formatting byte for byte: ``%.Nf`` for N = 0-6 over random magnitudes from
subnormals to 2^40, random bit patterns, exact binary ties (to the even digit), both
zeros and negative values that round to zero (``-0.000``), nan, inf and -inf; ``%d`` of
exact integers; whole rows of the log's format, with rows the kernel leaves to ``%`` (a
value from 2^40 on) in between, in order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware.flight_controller import LOG_ROW
from firmware.log_text import INTEGER, decimals_of, format_rows


def _both(values, decimals):
    fmt = ("%." + str(decimals) + "f\r\n") if decimals != INTEGER else "%d\r\n"
    rows = [(v,) for v in values]
    want = "".join(fmt % (int(v) if decimals == INTEGER else v,) for v in values)
    return format_rows(rows, np.array([decimals]), fmt), want


def test_fixed_point_is_percent_f_for_every_decimals():
    rng = np.random.default_rng(14)
    magnitudes = 10.0 ** rng.uniform(-12, math.log10(2.0**40), 40_000)
    values = (magnitudes * rng.choice([-1.0, 1.0], magnitudes.size)).tolist()
    bits = rng.integers(0, 2**63, 20_000, dtype=np.uint64) | (
        rng.integers(0, 2, 20_000, dtype=np.uint64) << np.uint64(63)
    )
    values += [v for v in bits.view(np.float64).tolist() if not abs(v) >= 2.0**40]
    ties = [k / 2.0**j for j in range(0, 22) for k in range(-41, 42, 2)]  # x.5 at some N
    edges = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-7, -1e-7, 0.0005,
             -0.0005, 0.00049999999999999999, 2.0**40 - 2.0**-12, -(2.0**40) + 1.0,
             math.nan, -math.nan, math.inf, -math.inf, 0.125, 0.375, 2.5, -2.5]  # fmt: skip
    for d in range(7):
        got, want = _both(values + ties + edges, d)
        assert got == want, d
    assert _both([-0.0001], 3)[0] == "-0.000\r\n"


def test_integer_fields_are_percent_d():
    got, want = _both([0.0, 1.0, -1.0, 7.0, 2.0**52, -(2.0**52) + 3.0, 123456789.0], INTEGER)
    assert got == want


def test_log_rows_with_rows_left_to_percent_in_between():
    rng = np.random.default_rng(3)
    rows = []
    for i in range(300):
        r = [float(x) for x in rng.normal(0.0, 1.0, 16) * 10.0 ** rng.integers(-8, 9, 16)]
        r[1], r[2] = int(rng.integers(0, 5)), int(rng.integers(0, 2))
        if i % 37 == 5:
            r[7] = 3.0e13  # beyond the kernel: this row by %
        if i % 41 == 7:
            r[3] = math.nan  # no set-point yet
        rows.append(tuple(r))
    dec = decimals_of(LOG_ROW)
    assert list(dec[:4]) == [3, INTEGER, INTEGER, 4]
    assert format_rows(rows, dec, LOG_ROW) == "".join(LOG_ROW % r for r in rows)
    assert format_rows([], dec, LOG_ROW) == ""


@pytest.mark.parametrize("bad", ["%.3f,%d", "%.3f,%s\r\n", "%.7f\r\n", "%g\r\n"])
def test_other_formats_are_refused(bad):
    with pytest.raises(ValueError):
        decimals_of(bad)
