"""JSON arrays of float64 values, byte for byte what ``json.dumps(array.tolist())`` writes,
compiled with numba (the ``bounds`` of /<robot>/feasibility, volley_common.feasibility).

Why compiled: nearly all of json.dumps' time on the certified bounds (a few thousand floats,
~3 ms) is CPython's shortest round-trip ``float.__repr__`` (David Gay's dtoa with big
integers: the outward-rounded end points need 16-17 digits). Here the same digits come from
exact 128-bit integer arithmetic in one compiled loop over all values:

- ``x = m 2^q`` (m < 2^53); with ``k = 16 - floor(log10 x)`` the scaled value
  ``X = x 10^k = m 5^k 2^(q+k)`` lies in [10^16, 10^17): ``P = m 5^k`` exactly (< 2^117),
  its integer part ``P >> s`` and its fraction bits (``s = -(q + k)``);
- the doubles that read back as x are those strictly inside (the ends too when m is even:
  ties round to even) ``X ± 10^k ulp/2``, ``= (P ± 5^k / 2) / 2^s`` (a quarter ulp below
  a power of two), all exact integers after scaling by 4;
- for n = 1..17 digits the correctly rounded ``D_n = round(X / 10^(17-n))`` is tested
  against that interval; the shortest n that reads back wins (the interval is symmetric
  except at powers of two, so a bisection on n finds it; at a power of two all n are tried,
  with ``D_n + 1`` as well, since the wider side is above). 17 digits always read back.
- the digits are written as Python's repr does (``format_float_short``, mode 'r'):
  positional for a decimal point position in (-4, 16], else ``d.ddde±XX``.

Values outside 1e-10 <= |x| < 1e16 (where 5^k or the shifts would not fit 128 bits: zero
aside, these are rare in bounds) are formatted by Python's repr and copied in; NaN and
±inf become ``NaN``/``Infinity``/``-Infinity`` as json.dumps writes them. The tests compare
the text with json.dumps on random and edge values; ``warm_up`` compiles (or loads numba's
on-disk cache) at a node's start-up.
"""

from __future__ import annotations

import numpy as np
from numba import njit

U64 = np.uint64
_M32 = U64(0xFFFFFFFF)
_POW5 = np.array([5**i for i in range(28)], dtype=np.uint64)
_POW10 = np.array([10**i for i in range(20)], dtype=np.uint64)
FAST_RANGE = (1e-10, 1e16)
#: the text of a value after NaN, Infinity, -Infinity (json.dumps' spelling), none: its own
_SPECIAL = (b"NaN", b"Infinity", b"-Infinity")


@njit(cache=True)
def _mul(a, b):
    """a * b of two uint64 as (hi, lo)."""
    a0, a1, b0, b1 = a & _M32, a >> U64(32), b & _M32, b >> U64(32)
    p0, p1, p2, p3 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p0 >> U64(32)) + (p1 & _M32) + (p2 & _M32)
    return p3 + (p1 >> U64(32)) + (p2 >> U64(32)) + (mid >> U64(32)), (p0 & _M32) | (mid << U64(32))


@njit(cache=True)
def _shl(hi, lo, n):
    """(hi, lo) << n for 0 <= n < 128 (bits above 128 dropped)."""
    if n == 0:
        return hi, lo
    if n >= 64:
        return lo << U64(n - 64), U64(0)
    return (hi << U64(n)) | (lo >> U64(64 - n)), lo << U64(n)


@njit(cache=True)
def _shr(hi, lo, n):
    """(hi, lo) >> n for 0 <= n < 128."""
    if n == 0:
        return hi, lo
    if n >= 64:
        return U64(0), hi >> U64(n - 64)
    return hi >> U64(n), (lo >> U64(n)) | (hi << U64(64 - n))


@njit(cache=True)
def _cmp(ah, al, bh, bl):
    """-1, 0, 1 as (ah, al) <, ==, > (bh, bl)."""
    if ah != bh:
        return -1 if ah < bh else 1
    if al != bl:
        return -1 if al < bl else 1
    return 0


@njit(cache=True)
def _add(hi, lo, v):
    s = lo + v
    return hi + (U64(1) if s < lo else U64(0)), s


@njit(cache=True)
def _sub(hi, lo, v):
    return hi - (U64(1) if lo < v else U64(0)), lo - v


@njit(cache=True)
def _scaled(m, q, k):
    """(integer part of X = m 2^q 10^k, fraction (hi, lo) of it in units of 2^-s, s, P hi, lo)
    with s >= 0 (module docstring); for s < 0 P is shifted left and s = 0."""
    ph, pl = _mul(m, _POW5[k])
    s = -(q + k)
    if s < 0:
        ph, pl = _shl(ph, pl, -s)
        s = 0
    il = _shr(ph, pl, s)[1]  # < 10^18 < 2^64 with a decade estimate off by at most one
    fh, fl = U64(0), U64(0)
    if s > 0:
        mh, ml = _shr(U64(0xFFFFFFFFFFFFFFFF), U64(0xFFFFFFFFFFFFFFFF), 128 - s)
        fh, fl = ph & mh, pl & ml
    return il, fh, fl, s, ph, pl


@njit(cache=True)
def _rounded(integer, fh, fl, s, j):
    """round-half-even(X / 10^j) for X = integer + fraction / 2^s."""
    frac = fh != 0 or fl != 0
    if j == 0:
        if s == 0:
            return integer
        hh, hl = _shl(U64(0), U64(1), s - 1)
        c = _cmp(fh, fl, hh, hl)
        return integer + U64(1) if c > 0 or (c == 0 and integer & U64(1)) else integer
    p = _POW10[j]
    d = integer // p
    r2 = U64(2) * (integer - d * p)
    if r2 > p or (r2 == p and (frac or d & U64(1))):
        d += U64(1)
    return d


@njit(cache=True)
def _inside(d, j, s, uh, ul, lh, ll, even):
    """Whether D 10^j (17-digit units) reads back as x: inside the scaled interval (lo, up)."""
    wh, wl = _shl(U64(0), d * _POW10[j], s + 2)
    cu, cl = _cmp(wh, wl, uh, ul), _cmp(wh, wl, lh, ll)
    return (cu < 0 or (cu == 0 and even)) and (cl > 0 or (cl == 0 and even))


@njit(cache=True)
def _shortest(x):
    """(digits D, decimal point position) of the shortest repr of a positive normal x in the
    fast range, Python's convention: x = 0.D * 10^decpt."""
    bits = np.float64(x).view(np.uint64)
    be = np.int64((bits >> U64(52)) & U64(0x7FF))
    m = (bits & U64(0xFFFFFFFFFFFFF)) | U64(1 << 52)
    q = be - 1075
    e10 = np.int64(np.floor(np.log10(x)))
    while True:  # the exact decade: 10^16 <= integer part < 10^17
        k = 16 - e10
        integer, fh, fl, s, ph, pl = _scaled(m, q, k)
        if integer < _POW10[16]:
            e10 -= 1
        elif integer >= _POW10[17]:
            e10 += 1
        else:
            break
    ph, pl = _shl(ph, pl, 2)
    half = U64(2) * _POW5[k]
    if s == 0:  # P was shifted left: the half-ulp in P units is larger by the same factor
        half = U64(2) * (_POW5[k] << U64(max(q + k, 0)))
    uh, ul = _add(ph, pl, half)
    power_of_two = m == U64(1 << 52) and be > 1
    lh, ll = _sub(ph, pl, half // U64(2) if power_of_two else half)
    even = (m & U64(1)) == U64(0)
    best, best_n = _rounded(integer, fh, fl, s, 0), 17
    if power_of_two:
        for n in range(1, 17):
            d = _rounded(integer, fh, fl, s, 17 - n)
            if _inside(d, 17 - n, s, uh, ul, lh, ll, even):
                best, best_n = d, n
                break
            if _inside(d + U64(1), 17 - n, s, uh, ul, lh, ll, even):
                best, best_n = d + U64(1), n
                break
    else:
        lo_n, hi_n = 0, 17  # lo_n fails (no digits), hi_n reads back
        tries = 0  # most end points need 16 or 17 digits: try 16, 15, then bisect
        while hi_n - lo_n > 1:
            mid = 16 - tries if tries < 2 and lo_n < 16 - tries < hi_n else (lo_n + hi_n) // 2
            tries += 1
            d = _rounded(integer, fh, fl, s, 17 - mid)
            if _inside(d, 17 - mid, s, uh, ul, lh, ll, even):
                hi_n, best, best_n = mid, d, mid
            else:
                lo_n = mid
    # value = best 10^(17 - best_n - k); decpt = digits + that exponent
    exp = 17 - best_n - k
    while best % U64(10) == U64(0):
        best //= U64(10)
        exp += 1
    ndig = 1
    while best >= _POW10[ndig]:
        ndig += 1
    return best, ndig, ndig + exp


@njit(cache=True)
def _put_digits(out, pos, d, ndig, point):
    """The ndig digits of d at out[pos], a '.' after the first ``point`` of them when
    0 < point < ndig; the new position."""
    end = pos + ndig + (1 if 0 < point < ndig else 0)
    i = end
    for k in range(ndig):  # from the last digit (a division by the constant 10)
        if 0 < point < ndig and k == ndig - point:
            i -= 1
            out[i] = 46  # .
        i -= 1
        out[i] = 48 + np.int64(d % U64(10))
        d //= U64(10)
    return end


@njit(cache=True)
def _put_zeros(out, pos, n):
    for i in range(n):
        out[pos + i] = 48
    return pos + max(n, 0)


@njit(cache=True)
def _put_float(out, pos, x):
    """repr(x) of a finite x in the fast range, or zero, at out[pos]; the new position."""
    if x < 0 or (x == 0 and np.signbit(x)):
        out[pos] = 45  # '-'
        pos += 1
        x = -x
    if x == 0:
        out[pos], out[pos + 1], out[pos + 2] = 48, 46, 48  # 0.0
        return pos + 3
    d, ndig, decpt = _shortest(x)
    if -4 < decpt <= 16:
        if decpt <= 0:  # 0.000ddd
            out[pos], out[pos + 1] = 48, 46
            return _put_digits(out, _put_zeros(out, pos + 2, -decpt), d, ndig, 0)
        if decpt >= ndig:  # ddd000.0
            pos = _put_zeros(out, _put_digits(out, pos, d, ndig, 0), decpt - ndig)
            out[pos], out[pos + 1] = 46, 48
            return pos + 2
        return _put_digits(out, pos, d, ndig, decpt)  # dd.ddd
    pos = _put_digits(out, pos, d, ndig, 1)  # d.ddde-XX
    e = decpt - 1
    out[pos], out[pos + 1] = 101, 45 if e < 0 else 43  # e-, e+
    pos, e = pos + 2, abs(e)
    if e >= 100:
        out[pos], pos, e = 48 + e // 100, pos + 1, e % 100
    out[pos], out[pos + 1] = 48 + e // 10, 48 + e % 10
    return pos + 2


@njit(cache=True)
def _put_value(out, pos, x, slot, blob, blob_at):
    """One value: the Python-made text ``blob[blob_at[slot]:blob_at[slot+1]]`` when slot >= 0
    (outside the fast range, or NaN/inf), else :func:`_put_float`."""
    if slot < 0:
        return _put_float(out, pos, x)
    for i in range(blob_at[slot], blob_at[slot + 1]):
        out[pos] = blob[i]
        pos += 1
    return pos


@njit(cache=True)
def _write_arrays(values, slots, blob, blob_at, starts, cols, out, ends):
    """Array a (values[starts[a]:starts[a+1]]) as JSON: a flat list when cols[a] < 0, else
    rows of cols[a] values. Its text ends at out[ends[a]] (begins where the previous ends)."""
    pos = 0
    for a in range(starts.size - 1):
        lo, hi, c = starts[a], starts[a + 1], cols[a]
        out[pos], pos = 91, pos + 1  # [
        rows = (hi - lo) // c if c > 0 else 1
        for r in range(rows):
            if r:
                out[pos], out[pos + 1], pos = 44, 32, pos + 2
            first, last = (lo + r * c, lo + (r + 1) * c) if c > 0 else (lo, hi)
            if c > 0:
                out[pos], pos = 91, pos + 1
            for i in range(first, last):
                if i > first:
                    out[pos], out[pos + 1], pos = 44, 32, pos + 2
                pos = _put_value(out, pos, values[i], slots[i], blob, blob_at)
            if c > 0:
                out[pos], pos = 93, pos + 1
        out[pos], pos = 93, pos + 1  # ]
        ends[a] = pos


def _fallback_texts(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per value its slot in a blob of Python-made texts (-1: the kernel formats it)."""
    a = np.abs(flat)
    slow = ~(((a >= FAST_RANGE[0]) & (a < FAST_RANGE[1])) | (a == 0))
    slots = np.full(flat.size, -1, np.int64)
    idx = np.flatnonzero(slow)
    texts = []
    for v in flat[idx].tolist():
        texts.append(b"NaN" if v != v else _SPECIAL[1 + (v < 0)] if abs(v) == float("inf") else repr(v).encode())
    slots[idx] = np.arange(idx.size)
    blob_at = np.zeros(idx.size + 1, np.int64)
    blob_at[1:] = np.cumsum([len(t) for t in texts], dtype=np.int64)
    blob = np.frombuffer(b"".join(texts), np.uint8) if texts else np.zeros(1, np.uint8)
    return slots, np.ascontiguousarray(blob), blob_at


def dumps_arrays(arrays: list[np.ndarray]) -> list[str]:
    """``json.dumps(a.tolist())`` for each float array ``a`` of 1 or 2 dimensions with at least
    one column (the caller keeps json.dumps for anything else)."""
    parts = [np.asarray(a, np.float64) for a in arrays]
    flat = np.ascontiguousarray(np.concatenate([p.reshape(-1) for p in parts])) if parts else np.zeros(0)
    starts = np.zeros(len(parts) + 1, np.int64)
    starts[1:] = np.cumsum([p.size for p in parts])
    cols = np.array([p.shape[1] if p.ndim == 2 else -1 for p in parts], np.int64)
    slots, blob, blob_at = _fallback_texts(flat)
    out = np.empty(32 * flat.size + 8 * (len(parts) + sum(p.shape[0] for p in parts if p.ndim == 2)) + 8, np.uint8)
    ends = np.zeros(len(parts), np.int64)
    _write_arrays(flat, slots, blob, blob_at, starts, cols, out, ends)
    text = out[: ends[-1] if len(parts) else 0].tobytes().decode("ascii")
    bounds = [0, *ends.tolist()]
    return [text[bounds[i] : bounds[i + 1]] for i in range(len(parts))]


def warm_up() -> int:
    """Compiles (or loads from numba's cache) the kernel on tiny inputs; the kernels run."""
    dumps_arrays([np.array([0.5, -1e-3, np.nan, 1e300, 0.0]), np.ones((2, 3))])
    return 1
