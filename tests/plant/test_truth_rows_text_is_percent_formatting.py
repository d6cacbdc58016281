"""``truth.csv``'s rows made whole by one compiled call (``plant_sim.float_text``:
``write_general6``, ``truth_text``) are Python's ``%``-formatting of ``TRUTH_ROW`` byte for
byte: ``%.6g`` over random magnitudes and bit patterns, exact binary ties, the layout's
boundaries (1e-05, 0.0001, 100000, 999999.5), both zeros, nan and the infinities; whole
rows (``%.3f`` time, 18 ``repr``, 7 ``%.6g``), rows the kernel leaves to ``%`` (a value of
1e6 and more, or below 1e-15) in between, in order."""

from __future__ import annotations

import math

import numpy as np

from plant_sim.float_text import truth_text, write_general6
from plant_sim.hil_plant import TRUTH_ROW


def _general6(v: float) -> str | None:
    out = np.zeros(32, dtype=np.uint8)
    n = write_general6(v, np.array([v]).view(np.uint64)[0], out, 0, np.empty(6, np.uint8))
    return None if n < 0 else out[:n].tobytes().decode("ascii")


def test_general6_is_percent_g():
    rng = np.random.default_rng(15)
    values = (rng.normal(0.0, 1.0, 30_000) * 10.0 ** rng.uniform(-16, 7, 30_000)).tolist()
    bits = rng.integers(0, 2**64 - 1, 10_000, dtype=np.uint64, endpoint=True)
    values += bits.view(np.float64).tolist()
    values += [k / 2.0**j for j in range(0, 60, 3) for k in range(1, 400, 7)]  # ties
    values += [0.0, -0.0, math.nan, math.inf, -math.inf, 1e-05, 9.99999e-05, 0.0001,
               100000.0, 999999.4, 999999.5, 123456.5, 0.5, 2.5e-5, -1.25e-3, 1.0000005,
               1e-15, 1.0000000000000001e-14]  # fmt: skip
    written = 0
    for v in values:
        got = _general6(v)
        if got is not None:
            assert got == "%.6g" % v, repr(v)  # noqa: UP031 (Python's %, the reference)
            written += 1
    assert written > 0.6 * len(values)  # random bit patterns are mostly left to %
    assert _general6(2e6) is None and _general6(1e-16) is None  # left to %


def test_truth_rows_are_the_row_format():
    rng = np.random.default_rng(4)
    n = 250
    states = rng.normal(0.0, 1.0, (n, 18)) * 10.0 ** rng.integers(-6, 5, (n, 18))
    rows = []
    for k in range(n):
        tensions = (rng.normal(900.0, 400.0, 3)).tolist()
        speeds = (rng.normal(0.0, 0.2, 3) * 10.0 ** rng.integers(-9, 1, 3)).tolist()
        wind = float(rng.normal(8.0, 2.0))
        if k % 31 == 4:
            tensions[1] = 1.5e6  # beyond the kernel: this row by %
        if k % 43 == 9:
            speeds[0] = 0.0
        rows.append((k * 0.01, *tensions, *speeds, wind))
    want = "".join(
        TRUTH_ROW % (r[0], *s, *r[1:]) for r, s in zip(rows, states.tolist(), strict=True)
    )
    assert truth_text(rows, states, TRUTH_ROW) == want
    assert truth_text([], states[:0], TRUTH_ROW) == ""
