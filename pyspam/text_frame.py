"""Engine layer: a frame of the text dump formatted as LAMMPS formats it, compiled (numba).

The text dump holds every coordinate and velocity at ``%.17g``, the shortest ``printf`` format that
gives back the double exactly. Formatting it was the analysis process's largest cost: 47-68 ms a
frame at N = 16384 through LAMMPS's own ``write_dump`` (C's ``printf``), against 42 ms for the
frame's whole SPAM analysis, and on two cores taken by LAMMPS's threads or ranks that time is taken
from the MD (issue 17). :func:`format_frame` writes the same bytes in a fifth of that (10 ms against
50 ms a frame, ``benchmarks/text_dump_cost.py``; 0.22-0.25 s against 1.45-1.55 s for Python's ``%``
on 2.4 million doubles, ``benchmarks/RESULTS.md`` "Session 8"), with integer arithmetic: a double
``x = m 2^e`` is ``m 5^s 2^(e+s)`` times ``10^-s``; with ``s <= 27`` the product ``m 5^s`` fits in
128 bits (two 64-bit words), and its shift by ``e + s`` bits, rounded half to even, is ``x 10^s``
rounded to 17 digits, exactly what a correctly rounded ``printf`` prints (as glibc's and Python's
``'%.17g' % x`` both are). The digits are then laid out by ``%g``'s rules (C11 7.21.6.1): exponent
form when the decimal exponent is below -4 or at least 17, trailing zeros removed, at least two
exponent digits.

Values outside ``1e-11 <= |x| < 1e17`` (and zeros, which are exact) are rare in a dump of the
free expansion; a frame holding one is formatted by Python's ``%`` instead, which gives the same
bytes, only slower. The tests compare this with Python's ``%.17g`` on random doubles of every
magnitude and with LAMMPS's own text dump of the same frames.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: 5**s for s = 0 .. 27 (5**27 < 2**63)
_POW5 = np.array([5 ** s for s in range(28)], dtype=np.uint64)
_TEN16 = 10 ** 16
_TEN17 = 10 ** 17
_MASK32 = (1 << 32) - 1


@njit(cache=True, inline="always")
def _mul_64x64(a, b):
    """The 128-bit product of two uint64 as (hi, lo)."""
    mask = np.uint64(_MASK32)
    s32 = np.uint64(32)
    a0, a1 = a & mask, a >> s32
    b0, b1 = b & mask, b >> s32
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> s32) + (p01 & mask) + (p10 & mask)
    lo = (p00 & mask) | ((mid & mask) << s32)
    hi = p11 + (p01 >> s32) + (p10 >> s32) + (mid >> s32)
    return hi, lo


#: _digits17's answers that are not digits
_TOO_BIG, _TOO_SMALL, _OUT_OF_RANGE = -1, -2, -3


@njit(cache=True)
def _digits17(m, e, d):
    """(floor(m 2^e 10^(16-d)), whether rounding half to even goes up), for 0 <= 16-d <= 27;
    else, or if the floor would not fit, one of the codes above first (the caller then tries
    the next d, or gives up)."""
    s = 16 - d
    if s < 0 or s > 27:
        return _OUT_OF_RANGE, False
    hi, lo = _mul_64x64(np.uint64(m), _POW5[s])
    t = e + s
    one = np.uint64(1)
    if t >= 0:  # an integer already: no rounding
        if t >= 63 or hi != 0 or lo > (np.uint64(_TEN17) >> np.uint64(t)):
            return _TOO_BIG, False
        return np.int64(lo << np.uint64(t)), False
    k = -t  # shift right by k bits, rounding half to even
    if k >= 128:
        return _TOO_SMALL, False  # below 1/2: nowhere near 17 digits
    if k >= 64:
        kk = k - 64
        q = hi >> np.uint64(kk)
        if kk == 0:
            half = one << np.uint64(63)
            above = lo > half
            tie = lo == half
        else:
            r_hi = hi & ((one << np.uint64(kk)) - one)
            half = one << np.uint64(kk - 1)
            above = r_hi > half or (r_hi == half and lo != 0)
            tie = r_hi == half and lo == 0
    else:
        if (hi >> np.uint64(k)) != 0:  # the quotient would pass 64 bits
            return _TOO_BIG, False
        q = lo >> np.uint64(k)
        if k > 0:
            q = q | (hi << np.uint64(64 - k))
        r = lo & ((one << np.uint64(k)) - one)
        half = one << np.uint64(k - 1)
        above = r > half
        tie = r == half
    if q >= np.uint64(_TEN17):
        return _TOO_BIG, False
    return np.int64(q), above or (tie and (q & one) == one)


@njit(cache=True)
def _write_int(buf, pos, v):
    """Write the decimal digits of the int64 ``v`` at ``pos``; returns the new position."""
    if v < 0:
        buf[pos] = 45  # '-'
        pos += 1
        v = -v
    n, w = 1, v
    while w >= 10:
        w //= 10
        n += 1
    for i in range(n - 1, -1, -1):
        buf[pos + i] = 48 + v % 10
        v //= 10
    return pos + n


@njit(cache=True)
def _write_g17(buf, pos, x, bits, digits):
    """Write ``x`` (its bits ``bits``, as int64) as ``%.17g`` at ``pos``; returns the new
    position, or -1 if ``x`` is outside the range this handles (the caller then formats the
    frame in Python)."""
    neg = bits < 0
    bexp = (bits >> 52) & 0x7FF
    frac = bits & ((np.int64(1) << 52) - 1)
    if bexp == 0x7FF:
        return -1  # inf, nan
    if bexp == 0 and frac == 0:  # +-0
        if neg:
            buf[pos] = 45
            pos += 1
        buf[pos] = 48
        return pos + 1
    ax = abs(x)
    if bexp == 0 or ax < 1e-11 or ax >= 1e17:
        return -1  # subnormal, or out of the range
    m = frac | (np.int64(1) << 52)
    e = bexp - 1075
    d = min(max(int(math.floor(math.log10(ax))), -11), 16)  # |x| in [1e-11, 1e17)
    # d = floor(log10 |x|) exactly: log10's estimate can be one off near a power of ten, so
    # the unrounded x 10^(16-d) must have 17 digits; then the rounding may carry to 18
    n, up = _digits17(m, e, d)
    for _ in range(3):
        if n == _OUT_OF_RANGE:
            return -1
        if n == _TOO_BIG:
            d += 1
        elif n == _TOO_SMALL or n < _TEN16:
            d -= 1
        else:
            break
        n, up = _digits17(m, e, d)
    if n < _TEN16:
        return -1
    if up:
        n += 1
        if n == _TEN17:  # 99999999999999999.5 and up: 1.0000000000000000e(d+1)
            n = _TEN16
            d += 1
    for i in range(17):  # the 17 digits of n
        digits[16 - i] = 48 + n % 10
        n //= 10
    last = 16
    while last > 0 and digits[last] == 48:  # %g drops trailing zeros
        last -= 1
    if neg:
        buf[pos] = 45
        pos += 1
    if d < -4 or d >= 17:  # d.ddde[+-]XX
        buf[pos] = digits[0]
        pos += 1
        if last > 0:
            buf[pos] = 46
            pos += 1
            for i in range(1, last + 1):
                buf[pos] = digits[i]
                pos += 1
        buf[pos] = 101  # 'e'
        if d < 0:
            buf[pos + 1] = 45
            ex = -d
        else:
            buf[pos + 1] = 43
            ex = d
        pos += 2
        if ex < 10:
            buf[pos] = 48
            pos += 1
        return _write_int(buf, pos, ex)
    if d >= 0:  # ddd.ddd
        for i in range(d + 1):
            buf[pos] = digits[i]
            pos += 1
        if last > d:
            buf[pos] = 46
            pos += 1
            for i in range(d + 1, last + 1):
                buf[pos] = digits[i]
                pos += 1
        return pos
    buf[pos] = 48  # 0.000ddd
    buf[pos + 1] = 46
    pos += 2
    for _ in range(-d - 1):
        buf[pos] = 48
        pos += 1
    for i in range(last + 1):
        buf[pos] = digits[i]
        pos += 1
    return pos


@njit(cache=True)
def _format_rows(ids, values):
    """The rows ``id v1 v2 ...\\n`` as bytes (uint8), or an empty array if a value is out of
    :func:`_write_g17`'s range."""
    n, k = values.shape
    bits = values.view(np.int64)
    buf = np.empty(n * (21 + 25 * k), dtype=np.uint8)  # an id, then k values of <= 24 chars
    digits = np.empty(17, dtype=np.uint8)
    pos = 0
    for i in range(n):
        pos = _write_int(buf, pos, ids[i])
        for j in range(k):
            buf[pos] = 32
            pos = _write_g17(buf, pos + 1, values[i, j], bits[i, j], digits)
            if pos < 0:
                return np.empty(0, dtype=np.uint8)
        buf[pos] = 10
        pos += 1
    return buf[:pos]


def format_rows(ids, values) -> bytes:
    """The dump's atom lines: ``%d`` of each id, then ``%.17g`` of each value, space-separated,
    one line per atom (LAMMPS's ``dump custom`` with ``format float %.17g``)."""
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    values = np.ascontiguousarray(values, dtype=np.float64)
    out = _format_rows(ids, values)
    if len(out) or not len(ids):
        return out.tobytes()
    fmt = "%d" + " %.17g" * values.shape[1] + "\n"  # a value out of the compiled range
    return "".join(fmt % (i, *row) for i, row in zip(ids.tolist(), values.tolist())).encode()


def format_frame(step: int, bounds, tilt, triclinic: bool, ids, values, columns,
                 boundary: str = "pp pp pp") -> bytes:
    """One frame of a LAMMPS ``dump custom`` text file, as LAMMPS writes it: the header (the step,
    the atom count, the box bounds at ``%-1.16e``, with the tilt factors for a triclinic box),
    then :func:`format_rows`. ``bounds`` are xlo xhi ylo yhi zlo zhi (for a triclinic box the
    bounding box, as LAMMPS writes it), ``tilt`` xy xz yz."""
    head = [f"ITEM: TIMESTEP\n{int(step)}\nITEM: NUMBER OF ATOMS\n{len(ids)}\n"]
    if triclinic:
        head.append(f"ITEM: BOX BOUNDS xy xz yz {boundary}\n")
        for k in range(3):
            head.append("%-1.16e %-1.16e %-1.16e\n" % (bounds[2 * k], bounds[2 * k + 1], tilt[k]))
    else:
        head.append(f"ITEM: BOX BOUNDS {boundary}\n")
        for k in range(3):
            head.append("%-1.16e %-1.16e\n" % (bounds[2 * k], bounds[2 * k + 1]))
    head.append("ITEM: ATOMS " + " ".join(columns) + "\n")
    return "".join(head).encode() + format_rows(ids, values)
