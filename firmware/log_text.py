"""Python's ``"%.Nf"`` and ``"%d"`` of float64 values, compiled: rows of comma-separated
fixed-point text, byte for byte what ``%``-formatting writes, for many rows in one call.

``firmware_log.csv`` writes a second's 100 rows of 16 values at each flush (lockstep);
``%``-formatting them takes about 3.5 us a row. Python's ``%.Nf`` is David Gay's ``dtoa``
in mode 3: the value's exact binary expansion rounded to N decimals, an exact tie to the
even last digit, a minus sign for every negative value (``-0.000`` for -0.0 and for a
negative value that rounds to zero), ``nan`` (whatever its sign), ``inf``, ``-inf``. Here
the same rounding is exact integer arithmetic on the double's significand and exponent:
|v| = m 2^e, so |v| 10^N rounded is (m 10^N) / 2^-e rounded, m 10^N < 2^73 as a 128-bit
integer in two 64-bit halves. Values of 2^40 and more (never in the log) are not written
here: :func:`fixed_rows` reports the row and the caller formats it with ``%``. ``%d``
fields take a float64 that is an exact integer (the mode, the armed flag). A test checks
it against ``%`` over millions of values (random magnitudes, exact ties, the signs of zero,
the ends of the range).
"""

from __future__ import annotations

import numpy as np

from .jit import jit

#: a field's ``decimals`` that asks for ``%d`` (the value an exact integer below 2^53)
INTEGER = -1
ROW_BYTES_MAX = 32  # a field's longest text here: a sign, 13 integer digits, ".", 6, ","

_U64_0, _U64_1 = np.uint64(0), np.uint64(1)
_M32, _U32, _U52 = np.uint64(0xFFFFFFFF), np.uint64(32), np.uint64(52)
_POW10 = np.array([10**k for k in range(7)], dtype=np.uint64)


@jit
def _write_uint(q, out, pos, min_digits):
    """The decimal digits of ``q`` (uint64), at least ``min_digits`` of them (zeros in
    front), at ``out[pos]``; returns the position after them."""
    n = 1
    t = q
    while t >= np.uint64(10):
        t //= np.uint64(10)
        n += 1
    if n < min_digits:
        n = min_digits
    for i in range(n - 1, -1, -1):
        out[pos + i] = np.uint8(np.uint64(48) + q % np.uint64(10))
        q //= np.uint64(10)
    return pos + n


@jit
def _write_fixed(bits, decimals, out, pos):
    """``"%.{decimals}f" % v`` at ``out[pos]``, the double v given by its ``bits``
    (uint64), ``decimals`` 0-6; returns the position after it, or -1 when |v| >= 2^40
    (not written)."""
    negative = (bits >> np.uint64(63)) != _U64_0
    biased = (bits >> _U52) & np.uint64(0x7FF)
    frac = bits & ((_U64_1 << _U52) - _U64_1)
    if biased == np.uint64(0x7FF):  # nan (its sign not written), inf, -inf
        if frac != _U64_0:
            out[pos], out[pos + 1], out[pos + 2] = 110, 97, 110
            return pos + 3
        if negative:
            out[pos] = 45
            pos += 1
        out[pos], out[pos + 1], out[pos + 2] = 105, 110, 102
        return pos + 3
    if biased == _U64_0:  # zero and the subnormals: m 2^-1074
        m, s = frac, 1074
    else:
        m, s = frac | (_U64_1 << _U52), 1075 - np.int64(biased)
    if s < 13:  # |v| >= 2^40
        return -1
    # P = m 10^N in 128 bits (m < 2^53, 10^N < 2^20: P < 2^73), then P / 2^s rounded
    ten = _POW10[decimals]
    a = (m & _M32) * ten  # < 2^52
    b = (m >> _U32) * ten  # < 2^41
    lo = (b << _U32) + a
    hi = (b >> _U32) + (_U64_1 if lo < a else _U64_0)
    if s >= 128:  # P < 2^73 <= 2^(s - 1): rounds to 0
        q = _U64_0
    else:
        us = np.uint64(s)
        if s >= 64:
            q = hi >> (us - np.uint64(64))
            r_hi = hi & ((_U64_1 << (us - np.uint64(64))) - _U64_1)
            r_lo = lo
            half_hi = _U64_0 if s == 64 else _U64_1 << (us - np.uint64(65))
            half_lo = (_U64_1 << np.uint64(63)) if s == 64 else _U64_0
        else:  # 13 <= s < 64: hi < 2^9, so q < 2^64
            q = (lo >> us) | (hi << (np.uint64(64) - us))
            r_hi = _U64_0
            r_lo = lo & ((_U64_1 << us) - _U64_1)
            half_hi = _U64_0
            half_lo = _U64_1 << (us - _U64_1)
        above = r_hi > half_hi or (r_hi == half_hi and r_lo > half_lo)
        tie = r_hi == half_hi and r_lo == half_lo
        if above or (tie and (q & _U64_1) != _U64_0):
            q += _U64_1
    if negative:
        out[pos] = 45
        pos += 1
    pos = _write_uint(q // ten, out, pos, 1)
    if decimals > 0:
        out[pos] = 46
        pos = _write_uint(q % ten, out, pos + 1, decimals)
    return pos


@jit
def _write_integer(v, out, pos):
    """``"%d" % int(v)`` at ``out[pos]``; -1 when ``v`` is not an integer below 2^53."""
    if not (v == np.floor(v) and abs(v) < 9007199254740992.0):
        return -1
    if v < 0.0:
        out[pos] = 45
        pos += 1
        v = -v
    return _write_uint(np.uint64(np.int64(v)), out, pos, 1)


@jit
def fixed_rows(values, bits, decimals, out, ends):
    """Each row of ``values`` (n, m) as its fields' text joined by "," and ended by
    "\\r\\n", field j ``"%.{decimals[j]}f"`` (or ``"%d"`` where ``decimals[j]`` is
    :data:`INTEGER`), one row after the other into ``out`` (``bits`` the values' uint64
    view) (uint8, at least
    ``n * m * ROW_BYTES_MAX`` bytes). ``ends[i]`` is where row i's text ends; a row with
    a value this does not write (:func:`_write_fixed`, :func:`_write_integer`) is left
    out, ``ends[i]`` its start negated minus one, for the caller to format. Returns the
    bytes written."""
    pos = 0
    for i in range(values.shape[0]):
        start = pos
        for j in range(values.shape[1]):
            d = decimals[j]
            if d == INTEGER:
                pos = _write_integer(values[i, j], out, pos)
            else:
                pos = _write_fixed(bits[i, j], d, out, pos)
            if pos < 0:
                break
            out[pos] = 44  # ","
            pos += 1
        if pos < 0:
            pos = start
            ends[i] = -start - 1
            continue
        out[pos - 1], out[pos] = 13, 10  # the last "," becomes "\r\n"
        pos += 1
        ends[i] = pos
    return pos


def format_rows(rows: list[tuple], decimals: np.ndarray, formats: str) -> str:
    """The rows' text, ``"".join(formats % row for row in rows)`` byte for byte, where
    ``formats`` is the row's ``%``-format of ``decimals``' fields (e.g. ``"%.3f,%d\\r\\n"``
    for ``[3, INTEGER]``): one compiled call for them all, ``%`` for a row it leaves out."""
    if not rows:
        return ""
    values = np.array(rows, dtype=np.float64)
    n, m = values.shape
    out = np.empty(n * m * ROW_BYTES_MAX, dtype=np.uint8)
    ends = np.empty(n, dtype=np.int64)
    size = fixed_rows(values, values.view(np.uint64), decimals, out, ends)
    if ends.min() >= 0:  # every row written
        return out[:size].tobytes().decode("ascii")
    text, start = [], 0
    for row, end in zip(rows, ends.tolist(), strict=True):
        if end < 0:
            text.append(formats % row)
        else:
            text.append(out[start:end].tobytes().decode("ascii"))
            start = end
    return "".join(text)


def decimals_of(formats: str) -> np.ndarray:
    """The ``decimals`` of a row format of ``%.Nf`` and ``%d`` fields joined by "," and
    ended by "\\r\\n" (ValueError for any other)."""
    if not formats.endswith("\r\n"):
        raise ValueError(f"{formats!r}: a row format ends with \\r\\n")
    out = []
    for field in formats[:-2].split(","):
        if field == "%d":
            out.append(INTEGER)
        elif field.startswith("%.") and field.endswith("f") and field[2:-1].isdigit():
            d = int(field[2:-1])
            if d > 6:
                raise ValueError(f"{field!r}: at most 6 decimals")
            out.append(d)
        else:
            raise ValueError(f"{field!r}: expected %.Nf or %d")
    return np.array(out, dtype=np.int64)
