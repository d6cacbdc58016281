"""Python's ``repr`` of float64 values, compiled: the shortest decimal that reads back as
the same double, in ``repr``'s layout, byte for byte, for many values in one call.

``truth.csv`` writes each state value as ``repr`` writes it (a second's 100 rows of 18
values at each flush). CPython's ``repr`` (David Gay's ``dtoa``, mode 0) takes about 0.7
us for a full-precision double; this is Ulf Adams' Ryu algorithm ("Ryu: fast
float-to-string conversion", PLDI 2018; the ``d2s.c`` of github.com/ulfjack/ryu, step for
step), which finds the same digits (the shortest that round to the value, of those the
nearest, a tie to even) with 64-bit arithmetic and two tables of powers of five, then
lays them out as ``repr`` does (``format_float_short`` of CPython's ``pystrtod.c``):
exponent notation for a decimal exponent below -4 or from 16 on (``1e-05``,
``1.5e+16``), otherwise positional with at least one digit after the point (``120.0``,
``0.00012``); ``inf``, ``-inf``, ``nan``. A test checks it against ``repr`` over millions
of values (random bit patterns, every binary exponent, the boundaries of the layout).
"""

from __future__ import annotations

import numpy as np

from .jit import jit

_POW5_INV_BITCOUNT = 125
_POW5_BITCOUNT = 125


def _tables() -> tuple[np.ndarray, np.ndarray]:
    """Ryu's ``DOUBLE_POW5_INV_SPLIT`` (342 rows) and ``DOUBLE_POW5_SPLIT`` (326 rows), as
    (low, high) 64-bit halves: 2^(bits(5^q) - 1 + 125) / 5^q rounded up, and 5^i to its top
    125 bits (Python's exact integers)."""
    inv = np.empty((342, 2), dtype=np.uint64)
    for q in range(342):
        p = 5**q
        v = (1 << (p.bit_length() - 1 + _POW5_INV_BITCOUNT)) // p + 1
        inv[q] = v & (2**64 - 1), v >> 64
    fwd = np.empty((326, 2), dtype=np.uint64)
    for i in range(326):
        p = 5**i
        shift = p.bit_length() - _POW5_BITCOUNT
        v = p >> shift if shift >= 0 else p << -shift
        fwd[i] = v & (2**64 - 1), v >> 64
    return inv, fwd


POW5_INV_SPLIT, POW5_SPLIT = _tables()
_M32 = np.uint64(0xFFFFFFFF)
_U32 = np.uint64(32)
_U64_0, _U64_1, _U64_2, _U64_4 = np.uint64(0), np.uint64(1), np.uint64(2), np.uint64(4)
_U64_5, _U64_10, _U64_100 = np.uint64(5), np.uint64(10), np.uint64(100)


@jit
def _pow5bits(e):
    return ((e * 1217359) >> 19) + 1


@jit
def _log10_pow2(e):
    return (e * 78913) >> 18


@jit
def _log10_pow5(e):
    return (e * 732923) >> 20


@jit
def _multiple_of_pow5(value, p):
    count = 0
    while value % _U64_5 == _U64_0:
        value //= _U64_5
        count += 1
    return count >= p


@jit
def _multiple_of_pow2(value, p):
    return (value & ((_U64_1 << np.uint64(p)) - _U64_1)) == _U64_0


@jit
def _umul128(m_lo, m_hi, x):
    """(high, low) 64-bit halves of m x, m given as its 32-bit halves, by 32-bit products."""
    a = m_lo * (x & _M32)
    b = m_lo * (x >> _U32)
    c = m_hi * (x & _M32)
    d = m_hi * (x >> _U32)
    mid1 = c + (a >> _U32)
    mid2 = b + (mid1 & _M32)
    return d + (mid1 >> _U32) + (mid2 >> _U32), (mid2 << _U32) | (a & _M32)


@jit
def _mul_shift(m, lo, hi, j):
    """(m * (hi 2^64 + lo)) >> j for 64 <= j < 128 (m < 2^56), by 32-bit halves."""
    m_lo, m_hi = m & _M32, m >> _U32
    high0, _ = _umul128(m_lo, m_hi, lo)
    high1, low1 = _umul128(m_lo, m_hi, hi)
    total = high0 + low1
    if total < high0:
        high1 += _U64_1
    dist = np.uint64(j - 64)
    if dist == _U64_0:
        return total
    return (high1 << (np.uint64(64) - dist)) | (total >> dist)


@jit
def shortest_digits(bits):
    """The shortest decimal of the finite non-zero double whose IEEE bits are ``bits``
    (its magnitude): (digits as an integer, decimal exponent), the value being digits x
    10^exponent. Ryu's ``d2d``."""
    mantissa = bits & np.uint64((1 << 52) - 1)
    exponent = np.int64((bits >> np.uint64(52)) & np.uint64(0x7FF))
    if exponent == 0:
        e2 = 1 - 1023 - 52 - 2
        m2 = mantissa
    else:
        e2 = exponent - 1023 - 52 - 2
        m2 = (_U64_1 << np.uint64(52)) | mantissa
    accept_bounds = (m2 & _U64_1) == _U64_0
    mv = _U64_4 * m2
    mm_shift = np.uint64(1) if (mantissa != _U64_0 or exponent <= 1) else _U64_0
    vr_trailing_zeros = False
    vm_trailing_zeros = False
    if e2 >= 0:
        q = _log10_pow2(e2) - (1 if e2 > 3 else 0)
        e10 = q
        k = _POW5_INV_BITCOUNT + _pow5bits(q) - 1
        i = -e2 + q + k
        lo, hi = POW5_INV_SPLIT[q, 0], POW5_INV_SPLIT[q, 1]
        vr = _mul_shift(mv, lo, hi, i)
        vp = _mul_shift(mv + _U64_2, lo, hi, i)
        vm = _mul_shift(mv - _U64_1 - mm_shift, lo, hi, i)
        if q <= 21:
            if mv % _U64_5 == _U64_0:
                vr_trailing_zeros = _multiple_of_pow5(mv, q)
            elif accept_bounds:
                vm_trailing_zeros = _multiple_of_pow5(mv - _U64_1 - mm_shift, q)
            elif _multiple_of_pow5(mv + _U64_2, q):
                vp -= _U64_1
    else:
        q = _log10_pow5(-e2) - (1 if -e2 > 1 else 0)
        e10 = q + e2
        i = -e2 - q
        k = _pow5bits(i) - _POW5_BITCOUNT
        j = q - k
        lo, hi = POW5_SPLIT[i, 0], POW5_SPLIT[i, 1]
        vr = _mul_shift(mv, lo, hi, j)
        vp = _mul_shift(mv + _U64_2, lo, hi, j)
        vm = _mul_shift(mv - _U64_1 - mm_shift, lo, hi, j)
        if q <= 1:
            vr_trailing_zeros = True
            if accept_bounds:
                vm_trailing_zeros = mm_shift == _U64_1
            else:
                vp -= _U64_1
        elif q < 63:
            vr_trailing_zeros = _multiple_of_pow2(mv, q)
    removed = 0
    last_removed = _U64_0
    if vm_trailing_zeros or vr_trailing_zeros:
        while True:
            vp_div = vp // _U64_10
            vm_div = vm // _U64_10
            if vp_div <= vm_div:
                break
            vm_mod = vm - _U64_10 * vm_div
            vr_div = vr // _U64_10
            vr_mod = vr - _U64_10 * vr_div
            vm_trailing_zeros = vm_trailing_zeros and vm_mod == _U64_0
            vr_trailing_zeros = vr_trailing_zeros and last_removed == _U64_0
            last_removed = vr_mod
            vr, vp, vm = vr_div, vp_div, vm_div
            removed += 1
        if vm_trailing_zeros:
            while True:
                vm_div = vm // _U64_10
                vm_mod = vm - _U64_10 * vm_div
                if vm_mod != _U64_0:
                    break
                vp_div = vp // _U64_10
                vr_div = vr // _U64_10
                vr_mod = vr - _U64_10 * vr_div
                vr_trailing_zeros = vr_trailing_zeros and last_removed == _U64_0
                last_removed = vr_mod
                vr, vp, vm = vr_div, vp_div, vm_div
                removed += 1
        if vr_trailing_zeros and last_removed == _U64_5 and vr % _U64_2 == _U64_0:
            last_removed = _U64_4  # exactly half way: round to even
        up = (vr == vm and (not accept_bounds or not vm_trailing_zeros)) or last_removed >= _U64_5
        output = vr + (_U64_1 if up else _U64_0)
    else:
        round_up = False
        vp_div = vp // _U64_100
        vm_div = vm // _U64_100
        if vp_div > vm_div:
            vr_div = vr // _U64_100
            vr_mod = vr - _U64_100 * vr_div
            round_up = vr_mod >= np.uint64(50)
            vr, vp, vm = vr_div, vp_div, vm_div
            removed += 2
        while True:
            vp_div = vp // _U64_10
            vm_div = vm // _U64_10
            if vp_div <= vm_div:
                break
            vr_div = vr // _U64_10
            vr_mod = vr - _U64_10 * vr_div
            round_up = vr_mod >= _U64_5
            vr, vp, vm = vr_div, vp_div, vm_div
            removed += 1
        output = vr + (_U64_1 if (vr == vm or round_up) else _U64_0)
    return output, e10 + removed


_ZERO, _NINE = ord("0"), ord("9")


@jit
def write_repr(x, bits, out, pos, digits):
    """``repr(x)`` of the float64 ``x`` (its IEEE bits ``bits``) as ASCII into ``out``
    (uint8) from ``pos``; returns the position after it (``out`` must have 24 bytes free;
    ``digits``: 20 bytes of scratch)."""
    negative = (bits >> np.uint64(63)) != _U64_0
    if x != x:
        for c in (110, 97, 110):  # nan
            out[pos] = c
            pos += 1
        return pos
    if negative:
        out[pos] = 45  # -
        pos += 1
    if x == np.inf or x == -np.inf:
        for c in (105, 110, 102):  # inf
            out[pos] = c
            pos += 1
        return pos
    if x == 0.0:
        out[pos], out[pos + 1], out[pos + 2] = _ZERO, 46, _ZERO  # 0.0
        return pos + 3
    output, exp10 = shortest_digits(bits & np.uint64((1 << 63) - 1))
    n = 0
    while output > _U64_0:
        d = output // _U64_10
        digits[19 - n] = _ZERO + np.uint8(output - _U64_10 * d)
        output = d
        n += 1
    first = 20 - n  # digits[first:20] are the digits, most significant first
    decpt = n + exp10  # the decimal point after this many digits
    if decpt <= -4 or decpt > 16:  # repr's exponent notation
        out[pos] = digits[first]
        pos += 1
        if n > 1:
            out[pos] = 46  # .
            pos += 1
            for k in range(first + 1, 20):
                out[pos] = digits[k]
                pos += 1
        e = decpt - 1
        out[pos] = 101  # e
        out[pos + 1] = 45 if e < 0 else 43  # - or +
        pos += 2
        e = -e if e < 0 else e
        if e >= 100:
            out[pos] = _ZERO + e // 100
            pos += 1
        out[pos] = _ZERO + (e // 10) % 10
        out[pos + 1] = _ZERO + e % 10
        return pos + 2
    if decpt <= 0:
        out[pos], out[pos + 1] = _ZERO, 46  # 0.
        pos += 2
        for _ in range(-decpt):
            out[pos] = _ZERO
            pos += 1
        for k in range(first, 20):
            out[pos] = digits[k]
            pos += 1
        return pos
    for k in range(n):
        if k == decpt:
            out[pos] = 46
            pos += 1
        out[pos] = digits[first + k]
        pos += 1
    if decpt >= n:
        for _ in range(decpt - n):
            out[pos] = _ZERO
            pos += 1
        out[pos], out[pos + 1] = 46, _ZERO  # .0
        pos += 2
    return pos


@jit
def write_rows(values, out):
    """The rows of ``values`` (n, m) as text into ``out`` (uint8, at least 25 m n bytes):
    each row's ``repr`` of its values joined by commas, a newline after each row. Returns
    the number of bytes written."""
    bits = values.view(np.uint64)
    digits = np.empty(20, dtype=np.uint8)
    pos = 0
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if j:
                out[pos] = 44  # ,
                pos += 1
            pos = write_repr(values[i, j], bits[i, j], out, pos, digits)
        out[pos] = 10  # \n
        pos += 1
    return pos


def reprs(values: np.ndarray) -> list[str]:
    """Each row of ``values`` (float64, (n, m)) as ``",".join(map(repr, row))``."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    out = np.empty(25 * values.size + values.shape[0] + 1, dtype=np.uint8)
    n = write_rows(values, out)
    return out[:n].tobytes().decode("ascii").split("\n")[:-1]


# ---------------------------------------------------------------- truth.csv's rows whole
#: 10^p, p = 0..19 (10^19 < 2^64): the scales of :func:`write_general6`
_POW10_64 = np.array([10**p for p in range(20)], dtype=np.uint64)


@jit
def _scaled_round(m, s, p):
    """round(m 10^p / 2^s), an exact tie to even, for m < 2^53, 10^p < 2^64 and
    33 <= s < 128 (m 10^p in 128 bits; the result below 2^64)."""
    hi, lo = _umul128(m & _M32, m >> _U32, _POW10_64[p])
    us = np.uint64(s)
    if s >= 64:
        q = hi >> (us - np.uint64(64))
        r_hi = hi & ((_U64_1 << (us - np.uint64(64))) - _U64_1)
        r_lo = lo
        half_hi = _U64_0 if s == 64 else _U64_1 << (us - np.uint64(65))
        half_lo = (_U64_1 << np.uint64(63)) if s == 64 else _U64_0
    else:
        q = (lo >> us) | (hi << (np.uint64(64) - us))
        r_hi = _U64_0
        r_lo = lo & ((_U64_1 << us) - _U64_1)
        half_hi = _U64_0
        half_lo = _U64_1 << (us - _U64_1)
    above = r_hi > half_hi or (r_hi == half_hi and r_lo > half_lo)
    tie = r_hi == half_hi and r_lo == half_lo
    if above or (tie and (q & _U64_1) != _U64_0):
        q += _U64_1
    return q


@jit
def write_general6(x, bits, out, pos, digits):
    """``"%.6g" % x`` of the float64 ``x`` (its IEEE bits ``bits``) as ASCII into ``out``
    from ``pos`` (``digits``: 6 bytes of scratch at least); returns the position after
    it, or -1 (nothing written) for a value it does not write: nonzero with a decimal
    exponent (of its six digits) outside -14..5.

    Python's ``%.6g`` is ``dtoa`` in mode 2: the exact value rounded to 6 significant
    digits (a tie to even); exponent notation (``1.5e-05``, two exponent digits at
    least) for an exponent below -4 or from 6 on, else positional; trailing zeros and a
    bare point dropped; ``0``, ``-0``, ``nan``, ``inf``, ``-inf``. The digits here: q =
    round(|x| 10^(5 - X)) by exact integers (|x| = m 2^-s), the exponent X found from
    ``log10`` and put right by the rule 10^5 <= q < 10^6."""
    negative = (bits >> np.uint64(63)) != _U64_0
    if x != x:
        out[pos], out[pos + 1], out[pos + 2] = 110, 97, 110  # nan
        return pos + 3
    if x == np.inf or x == -np.inf:
        if negative:
            out[pos] = 45
            pos += 1
        out[pos], out[pos + 1], out[pos + 2] = 105, 110, 102  # inf
        return pos + 3
    if x == 0.0:
        if negative:
            out[pos] = 45
            pos += 1
        out[pos] = _ZERO
        return pos + 1
    a = abs(x)
    if not (1e-15 < a < 1e6):
        return -1
    biased = np.int64((bits >> np.uint64(52)) & np.uint64(0x7FF))
    frac = bits & ((_U64_1 << np.uint64(52)) - _U64_1)
    m = frac | (_U64_1 << np.uint64(52))  # normal: 1e-15 is far above the subnormals
    s = 1075 - biased  # |x| = m 2^-s, 33 <= s < 103 here
    e10 = np.int64(np.floor(np.log10(a)))
    if e10 > 5 or e10 < -14:
        e10 = 5 if e10 > 5 else -14
    q = _scaled_round(m, s, 5 - e10)
    if q >= np.uint64(1000000):
        e10 += 1
        if e10 > 5:
            return -1
        q = _scaled_round(m, s, 5 - e10)
    elif q < np.uint64(100000):
        e10 -= 1
        if e10 < -14:
            return -1
        q = _scaled_round(m, s, 5 - e10)
    if q < np.uint64(100000) or q >= np.uint64(1000000):
        return -1  # (cannot happen: X from log10 is off by one at most)
    for k in range(5, -1, -1):
        digits[k] = np.uint8(np.uint64(_ZERO) + q % _U64_10)
        q //= _U64_10
    n = 6
    while digits[n - 1] == _ZERO:  # the leading digit is not 0: stops at 1
        n -= 1
    if negative:
        out[pos] = 45
        pos += 1
    if e10 < -4:  # exponent notation (e10 <= 5 always here)
        out[pos] = digits[0]
        pos += 1
        if n > 1:
            out[pos] = 46
            pos += 1
            for k in range(1, n):
                out[pos] = digits[k]
                pos += 1
        e = -e10
        out[pos], out[pos + 1] = 101, 45  # e-
        out[pos + 2] = _ZERO + e // 10
        out[pos + 3] = _ZERO + e % 10
        return pos + 4
    if e10 < 0:
        out[pos], out[pos + 1] = _ZERO, 46  # 0.
        pos += 2
        for _ in range(-e10 - 1):
            out[pos] = _ZERO
            pos += 1
        for k in range(n):
            out[pos] = digits[k]
            pos += 1
        return pos
    for k in range(e10 + 1):  # the integer digits
        out[pos] = digits[k] if k < n else _ZERO
        pos += 1
    if n > e10 + 1:
        out[pos] = 46
        pos += 1
        for k in range(e10 + 1, n):
            out[pos] = digits[k]
            pos += 1
    return pos


@jit
def write_truth_rows(states, others, out, ends):
    """``truth.csv``'s rows after their time: row i is the ``repr`` of each of
    ``states[i]`` and ``"%.6g"`` of each of ``others[i]``, joined by commas and ended by
    "\r\n" (``hil_plant.TRUTH_ROW`` after its ``"%.3f,"``), one after the other into
    ``out`` (uint8, at least ``26 (m + k)`` bytes a row). ``ends[i]`` is where row i ends,
    or -1 for a row with a value :func:`write_general6` leaves out (not written: the
    caller formats it). Returns the bytes written."""
    state_bits, other_bits = states.view(np.uint64), others.view(np.uint64)
    digits = np.empty(20, dtype=np.uint8)
    pos = 0
    for i in range(states.shape[0]):
        start = pos
        for j in range(states.shape[1]):
            if j:
                out[pos] = 44
                pos += 1
            pos = write_repr(states[i, j], state_bits[i, j], out, pos, digits)
        for j in range(others.shape[1]):
            out[pos] = 44
            pos = write_general6(others[i, j], other_bits[i, j], out, pos + 1, digits)
            if pos < 0:
                break
        if pos < 0:
            pos = start
            ends[i] = -1
            continue
        out[pos], out[pos + 1] = 13, 10
        pos += 2
        ends[i] = pos
    return pos


def truth_text(rows: list[tuple], states: np.ndarray, row_format: str) -> str:
    """The text of ``truth.csv`` rows, ``"".join(row_format % (r[0], *state, *r[1:]))``
    byte for byte, for ``rows`` (time, then the values written ``%.6g``) and ``states``
    (float64 (n, m), written as ``repr``), ``row_format`` being ``"%.3f,"``, ``"%r,"`` m
    times, the others' ``"%.6g"`` joined by commas, ``"\r\n"``: all but the time by one
    compiled call (:func:`write_truth_rows`), the time by ``%`` (``"%.3f,"``), and
    ``row_format`` for a row the call leaves out."""
    if not row_format.startswith(_TIME_FORMAT):
        raise ValueError(f"{row_format!r}: a truth row starts with {_TIME_FORMAT!r}")
    if not rows:
        return ""
    values = np.array(rows, dtype=np.float64)
    others = np.ascontiguousarray(values[:, 1:])
    states = np.ascontiguousarray(states, dtype=np.float64)
    n = len(rows)
    out = np.empty(n * 26 * (states.shape[1] + others.shape[1]), dtype=np.uint8)
    ends = np.empty(n, dtype=np.int64)
    size = write_truth_rows(states, others, out, ends)
    text = out[:size].tobytes().decode("ascii")
    parts, start = [], 0
    for i, (row, end) in enumerate(zip(rows, ends.tolist(), strict=True)):
        if end < 0:
            parts.append(row_format % (row[0], *states[i].tolist(), *row[1:]))
        else:
            parts += (_TIME_FORMAT % row[0], text[start:end])
            start = end
    return "".join(parts)


_TIME_FORMAT = "%.3f,"  # the time of a truth row (by %: the plant has no fixed-point kernel)
