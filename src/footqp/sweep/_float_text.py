"""CSV rows of a block written straight into one byte buffer (compiled, no per-cell strings).

:func:`csv_block_bytes` is what the CSV writer (:mod:`footqp.sweep.writers`) calls.

The text of a float is the one pyarrow's ``cast(float64 -> string)`` gives it (Arrow's
formatter: double-conversion's shortest round-trip digits, decimal notation for a first
digit at 10^-6 .. 10^9, otherwise ``d.ddde+X`` / ``d.ddde-X``; ``-0``, ``inf``, ``-inf``);
NaN is an empty cell (a null in pyarrow's CSV writer).  The shortest digits are found
with Ryu (Ulf Adams, "Ryu: fast float-to-string conversion", PLDI 2018): the shortest
decimal in the rounding interval of the double (its bounds included when the significand
is even, as double-conversion and ``repr`` do), the closest one to the exact value among
those, ties to even.  The 128-bit products Ryu needs are LLVM ``i128`` arithmetic.

``tests/test_csv_text.py`` checks the bytes against pyarrow's cast on uniform bit
patterns, powers of ten and their neighbours, subnormals, the extremes, integers to 2^53
and 17-digit values.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from .writers import _NEEDS_QUOTES, text_codes

__all__ = ["MAX_FLOAT_CHARS", "block_width", "csv_block_bytes", "format_block", "format_floats"]

#: The longest text of a float: ``-0.0000012345678901234567`` is 25 bytes.
MAX_FLOAT_CHARS = 25

_POW5_INV_BITCOUNT = 125
_POW5_BITCOUNT = 125


def _tables() -> tuple[np.ndarray, np.ndarray]:
    """Ryu's tables: 2^k / 5^q + 1 (k = 125 + bits(5^q) - 1) and 5^i scaled to 125 bits,
    each as (low, high) 64-bit words."""
    mask = (1 << 64) - 1
    inv = np.zeros((342, 2), dtype=np.uint64)
    for q in range(342):
        p = 5**q
        v = (1 << (p.bit_length() - 1 + _POW5_INV_BITCOUNT)) // p + 1
        inv[q] = (v & mask, v >> 64)
    fwd = np.zeros((326, 2), dtype=np.uint64)
    for i in range(326):
        p = 5**i
        shift = p.bit_length() - _POW5_BITCOUNT
        v = p >> shift if shift > 0 else p << -shift
        fwd[i] = (v & mask, v >> 64)
    return inv, fwd


POW5_INV_SPLIT, POW5_SPLIT = _tables()
_POW10 = np.array([10**k for k in range(20)], dtype=np.uint64)
_PAIRS = np.frombuffer("".join(f"{k:02d}" for k in range(100)).encode(), dtype=np.uint8).copy()


@intrinsic
def _mul_shift(typingctx, m, lo, hi, j):
    """``(m * (hi * 2^64 + lo)) >> j`` truncated to 64 bits, 64 <= j < 192 (i128 arithmetic)."""
    sig = types.uint64(types.uint64, types.uint64, types.uint64, types.int64)

    def codegen(context, builder, signature, args):
        m_, lo_, hi_, j_ = args
        i128 = ir.IntType(128)
        m128 = builder.zext(m_, i128)
        b0 = builder.mul(m128, builder.zext(lo_, i128))
        b2 = builder.mul(m128, builder.zext(hi_, i128))
        s = builder.add(builder.lshr(b0, ir.Constant(i128, 64)), b2)
        sh = builder.zext(builder.sub(j_, ir.Constant(ir.IntType(64), 64)), i128)
        return builder.trunc(builder.lshr(s, sh), ir.IntType(64))

    return sig, codegen


@njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _pow5_factor(v):
    count = 0
    while v > 0:
        q = v // np.uint64(5)
        if v - q * np.uint64(5) != 0:
            break
        v = q
        count += 1
    return count


@njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _shortest(ieee_m, ieee_e):
    """Ryu's d2d: the shortest decimal ``output * 10^exp`` of a finite, nonzero double."""
    u1 = np.uint64(1)
    if ieee_e == 0:
        e2 = 1 - 1023 - 52 - 2
        m2 = ieee_m
    else:
        e2 = ieee_e - 1023 - 52 - 2
        m2 = (u1 << np.uint64(52)) | ieee_m
    even = (m2 & u1) == 0
    accept = even
    mv = np.uint64(4) * m2
    mm_shift = np.uint64(1) if (ieee_m != 0 or ieee_e <= 1) else np.uint64(0)
    vm_tz = False
    vr_tz = False
    if e2 >= 0:
        q = ((e2 * 78913) >> 18) - (1 if e2 > 3 else 0)
        e10 = q
        k = _POW5_INV_BITCOUNT + (((q * 1217359) >> 19) + 1) - 1
        i = -e2 + q + k
        lo = POW5_INV_SPLIT[q, 0]
        hi = POW5_INV_SPLIT[q, 1]
        vr = _mul_shift(mv, lo, hi, i)
        vp = _mul_shift(mv + np.uint64(2), lo, hi, i)
        vm = _mul_shift(mv - u1 - mm_shift, lo, hi, i)
        if q <= 21:
            if mv % np.uint64(5) == 0:
                vr_tz = _pow5_factor(mv) >= q
            elif accept:
                vm_tz = _pow5_factor(mv - u1 - mm_shift) >= q
            else:
                if _pow5_factor(mv + np.uint64(2)) >= q:
                    vp -= u1
    else:
        q = (((-e2) * 732923) >> 20) - (1 if -e2 > 1 else 0)
        e10 = q + e2
        i = -e2 - q
        k = (((i * 1217359) >> 19) + 1) - _POW5_BITCOUNT
        j = q - k
        lo = POW5_SPLIT[i, 0]
        hi = POW5_SPLIT[i, 1]
        vr = _mul_shift(mv, lo, hi, j)
        vp = _mul_shift(mv + np.uint64(2), lo, hi, j)
        vm = _mul_shift(mv - u1 - mm_shift, lo, hi, j)
        if q <= 1:
            vr_tz = True
            if accept:
                vm_tz = mm_shift == 1
            else:
                vp -= u1
        elif q < 63:
            vr_tz = (mv & ((u1 << np.uint64(q)) - u1)) == 0
    removed = 0
    last = np.uint64(0)
    ten = np.uint64(10)
    if vm_tz or vr_tz:
        while True:
            vp10 = vp // ten
            vm10 = vm // ten
            if vp10 <= vm10:
                break
            vr10 = vr // ten
            vm_tz = vm_tz and (vm - vm10 * ten == 0)
            vr_tz = vr_tz and last == 0
            last = vr - vr10 * ten
            vr = vr10
            vp = vp10
            vm = vm10
            removed += 1
        if vm_tz:
            while True:
                vm10 = vm // ten
                if vm - vm10 * ten != 0:
                    break
                vr10 = vr // ten
                vr_tz = vr_tz and last == 0
                last = vr - vr10 * ten
                vr = vr10
                vp = vp // ten
                vm = vm10
                removed += 1
        if vr_tz and last == 5 and vr % np.uint64(2) == 0:
            last = np.uint64(4)  # round to even: the exact value ends in 50..0
        up = (vr == vm and (not accept or not vm_tz)) or last >= 5
        output = vr + (u1 if up else np.uint64(0))
    else:
        round_up = False
        hundred = np.uint64(100)
        vp100 = vp // hundred
        vm100 = vm // hundred
        if vp100 > vm100:
            vr100 = vr // hundred
            round_up = vr - vr100 * hundred >= 50
            vr = vr100
            vp = vp100
            vm = vm100
            removed += 2
        while True:
            vp10 = vp // ten
            vm10 = vm // ten
            if vp10 <= vm10:
                break
            vr10 = vr // ten
            round_up = vr - vr10 * ten >= 5
            vr = vr10
            vp = vp10
            vm = vm10
            removed += 1
        output = vr + (u1 if (vr == vm or round_up) else np.uint64(0))
    return output, e10 + removed


@intrinsic
def _bit_length(typingctx, v):
    """The number of bits of ``v > 0`` (64 - count of leading zeros)."""
    sig = types.int64(types.uint64)

    def codegen(context, builder, signature, args):
        (x,) = args
        lz = builder.ctlz(x, ir.Constant(ir.IntType(1), 1))
        return builder.sub(ir.Constant(ir.IntType(64), 64), lz)

    return sig, codegen


@njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _digits(v):
    """The number of decimal digits of ``v > 0`` (1..20): log10 from the bit length
    (``* 1233 >> 12`` is ``* log10(2)``, exact to 2^64), one comparison to settle it."""
    t = (_bit_length(v) * 1233) >> 12
    return t + 1 if v >= _POW10[t] else t


@njit(nogil=True, cache=True, error_model="numpy", inline="always")
def _eight(buf, at, w):
    """The 8 digits of ``w < 10^8`` (with leading zeros) at ``buf[at:at + 8]``."""
    a = w // np.uint32(10000)
    b = w - a * np.uint32(10000)
    a1 = a // np.uint32(100)
    a2 = np.uint32(2) * (a - a1 * np.uint32(100))
    b1 = b // np.uint32(100)
    b2 = np.uint32(2) * (b - b1 * np.uint32(100))
    a1 = np.uint32(2) * a1
    b1 = np.uint32(2) * b1
    buf[at] = _PAIRS[a1]
    buf[at + 1] = _PAIRS[a1 + np.uint32(1)]
    buf[at + 2] = _PAIRS[a2]
    buf[at + 3] = _PAIRS[a2 + np.uint32(1)]
    buf[at + 4] = _PAIRS[b1]
    buf[at + 5] = _PAIRS[b1 + np.uint32(1)]
    buf[at + 6] = _PAIRS[b2]
    buf[at + 7] = _PAIRS[b2 + np.uint32(1)]


@njit(nogil=True, cache=True, error_model="numpy")
def _format_block(bits, kinds, codes, text, text_ends, buf):
    """The rows' CSV text into ``buf``; returns its length.  One function with no array
    passed to a callee in the loop (numba would count references per cell)."""
    n_rows = bits.shape[1] if bits.shape[0] else codes.shape[1]
    n_cols = kinds.size
    u0 = np.uint64(0)
    u1 = np.uint64(1)
    ten = np.uint64(10)
    frac_mask = np.uint64((1 << 52) - 1)
    pos = 0
    scratch = np.zeros(16, dtype=np.uint8)
    for r in range(n_rows):
        for c in range(n_cols):
            if c:
                buf[pos] = 44  # ','
                pos += 1
            kind = kinds[c]
            if kind < 0:
                code = codes[-kind - 1, r]
                start = text_ends[code - 1] if code else 0
                for b in range(start, text_ends[code]):
                    buf[pos] = text[b]
                    pos += 1
                continue
            x = bits[kind, r]
            ieee_m = x & frac_mask
            ieee_e = np.int64((x >> np.uint64(52)) & np.uint64(0x7FF))
            if ieee_e == 0x7FF and ieee_m != u0:
                continue  # NaN: an empty cell
            if (x >> np.uint64(63)) != u0:
                buf[pos] = 45  # '-'
                pos += 1
            if ieee_e == 0x7FF:
                buf[pos] = 105  # 'inf'
                buf[pos + 1] = 110
                buf[pos + 2] = 102
                pos += 3
                continue
            if ieee_e == 0 and ieee_m == u0:
                buf[pos] = 48  # '0' / '-0'
                pos += 1
                continue
            # an integer below 2^53: its digits directly (zeros, counts, grid values)
            e2 = ieee_e - 1075
            out = u0
            exp = 0
            small = False
            if -52 <= e2 <= 0:
                m2 = (u1 << np.uint64(52)) | ieee_m
                sh = np.uint64(-e2)
                if (m2 & ((u1 << sh) - u1)) == u0:
                    out = m2 >> sh
                    small = True
            if not small:
                out, exp = _shortest(ieee_m, ieee_e)
            while True:  # no trailing zeros in the digits (double-conversion's form)
                q = out // ten
                if out - q * ten != u0:
                    break
                out = q
                exp += 1
            n = _digits(out)
            point = exp + n  # the value is 0.<digits> x 10^point
            e10 = point - 1
            plain = -6 <= e10 < 10
            # where the digits go: after "0.000" / one place right of a point to come
            if plain and point <= 0:
                buf[pos] = 48
                buf[pos + 1] = 46
                pos += 2
                for _ in range(-point):
                    buf[pos] = 48
                    pos += 1
                d0 = pos
            elif plain and point >= n:
                d0 = pos
            else:
                d0 = pos + 1
            # the digits in groups of 8 from the right (fixed-size, no loop on the count);
            # the leading group (1..8 digits) is written as 8 into a scratch row and its
            # last k copied as 8 bytes: the bytes past it are overwritten by what follows
            v = out
            k = n
            e8 = np.uint64(100000000)
            if k > 16:
                hi = v // e8
                _eight(buf, d0 + k - 8, np.uint32(v - hi * e8))
                v = hi
                k -= 8
            if k > 8:
                hi = v // e8
                lo = np.uint32(v - hi * e8)
                _eight(scratch, 0, np.uint32(hi))
                for b in range(8):
                    buf[d0 + b] = scratch[8 - (k - 8) + b]
                _eight(buf, d0 + k - 8, lo)
            else:
                _eight(scratch, 0, np.uint32(v))
                for b in range(8):
                    buf[d0 + b] = scratch[8 - k + b]
            if plain:
                if point <= 0:
                    pos = d0 + n
                elif point >= n:
                    pos = d0 + n
                    for _ in range(point - n):
                        buf[pos] = 48
                        pos += 1
                else:  # digits[:point] '.' digits[point:]
                    for b in range(point):
                        buf[pos + b] = buf[pos + b + 1]
                    buf[pos + point] = 46
                    pos += n + 1
                continue
            buf[pos] = buf[pos + 1]  # d.ddde+X
            if n > 1:
                buf[pos + 1] = 46
                pos += n + 1
            else:
                pos += 1
            buf[pos] = 101  # 'e'
            buf[pos + 1] = 43 if e10 > 0 else 45
            pos += 2
            a = e10 if e10 > 0 else -e10
            if a >= 100:
                buf[pos] = 48 + a // 100
                pos += 1
            if a >= 10:
                buf[pos] = 48 + (a // 10) % 10
                pos += 1
            buf[pos] = 48 + a % 10
            pos += 1
        buf[pos] = 10  # '\n'
        pos += 1
    return pos


def block_width(n_float: int, text_ends: np.ndarray, n_text: int) -> int:
    """The most bytes a row can take: every float at its longest, the longest text."""
    width = 1 + n_float * (MAX_FLOAT_CHARS + 1)
    if n_text and text_ends.size:
        width += n_text * (int(np.diff(text_ends, prepend=0).max()) + 1)
    return width


def format_block(floats: np.ndarray, kinds: np.ndarray, codes: np.ndarray,
                 text: np.ndarray, text_ends: np.ndarray,
                 out: np.ndarray | None = None) -> np.ndarray:
    """The CSV rows of a block (no header), as pyarrow's CSV writer gives them.

    Parameters
    ----------
    floats
        ``(n_float, rows)`` float64: the float columns, one a row (C order, or a slice
        of columns of such an array).
    kinds
        Per output column: ``j >= 0`` is float column ``j``; ``-t - 1`` is text column ``t``.
    codes
        ``(n_text, rows)`` int64: which distinct text each row of a text column has.
    text, text_ends
        The distinct texts' UTF-8 bytes, one after the other, and where each ends.
    out
        A byte buffer to write into, at least ``rows * block_width(...) + 16`` long (the
        last number may write up to 8 bytes past its end before they are overwritten)
        (default: a new one).

    Returns
    -------
    numpy.ndarray
        The text: a view of the buffer's start.
    """
    n_rows = floats.shape[1] if floats.shape[0] else codes.shape[1]
    need = n_rows * block_width(floats.shape[0], text_ends, codes.shape[0]) + 16
    if out is None or out.size < need:
        out = np.empty(need, dtype=np.uint8)
    bits = floats.view(np.uint64) if floats.dtype == np.float64 else \
        np.asarray(floats, dtype=np.float64).view(np.uint64)
    n = _format_block(bits, np.ascontiguousarray(kinds, dtype=np.int64),
                      np.asarray(codes, dtype=np.int64),
                      np.ascontiguousarray(text, dtype=np.uint8),
                      np.ascontiguousarray(text_ends, dtype=np.int64), out)
    return out[:n]


def format_floats(values: np.ndarray) -> list[bytes]:
    """Each value's text (NaN: ``b""``), for tests against pyarrow's cast."""
    v = np.ascontiguousarray(values, dtype=np.float64).reshape(1, -1)
    out = format_block(v, np.zeros(1, dtype=np.int64), np.zeros((0, v.shape[1]), np.int64),
                       np.zeros(0, np.uint8), np.zeros(0, np.int64))
    return out.tobytes().split(b"\n")[:-1]


def _text_codes(values, m: int):
    """A text column as (codes, its distinct values' UTF-8 bytes), or ``None`` when it is
    not ``m`` long or not a few distinct ``str`` (:func:`~footqp.sweep.writers.text_codes`)."""
    v = np.asarray(values, dtype=object).reshape(-1)
    if v.size != m:
        return None
    return text_codes(v)


def csv_block_bytes(columns: Mapping[str, np.ndarray], names: Sequence[str],
                    strings: Sequence[bool], m: int, pool=None, buffers: list | None = None):
    """The CSV rows of a block (no header) formatted straight into bytes, or ``None``.

    The same bytes as pyarrow's CSV writer on the block's Arrow batch (the float text
    of ``cast(float64 -> string)``, NaN an empty cell, text unquoted), by the compiled
    formatter :func:`format_block`.  ``None`` when a text column is not a few
    distinct plain ``str`` (many values, ``None``, a value that needs quotes): pyarrow
    then writes the block (or says what is wrong).  With a ``pool`` (an executor) each
    half of the block is formatted in its own thread (the formatter frees the GIL).
    ``buffers`` (a list of two) keeps the two byte buffers from block to block: the
    text returned is a view of them, valid until the next call with the same list.

    Returns a list of byte arrays, in order.
    """
    if m == 0:
        return []
    floats = [k for k, t in zip(names, strings, strict=True) if not t]
    texts = [k for k, t in zip(names, strings, strict=True) if t]
    codes = np.zeros((len(texts), m), dtype=np.int64)
    words: list[bytes] = []
    for j, k in enumerate(texts):
        got = _text_codes(columns[k], m)
        if got is None:
            return None
        codes[j] = got[0] + len(words)
        words.extend(got[1])
    if any(_NEEDS_QUOTES.intersection(w.decode()) for w in words):
        return None
    text = np.frombuffer(b"".join(words), dtype=np.uint8)
    text_ends = np.cumsum([len(w) for w in words], dtype=np.int64)
    block = np.empty((len(floats), m), dtype=np.float64)  # a column a row: plain copies
    for j, k in enumerate(floats):
        v = np.asarray(columns[k])
        if v.shape != (m,):
            return None  # pyarrow names what is wrong (no broadcasting here)
        block[j] = v
    it = iter(range(len(floats)))
    kinds = np.array([-(texts.index(k) + 1) if t else next(it)
                      for k, t in zip(names, strings, strict=True)], dtype=np.int64)
    width = block_width(len(floats), text_ends, len(texts))
    if buffers is None:
        buffers = [None, None]
    for i in (0, 1):  # one buffer per half, grown as needed
        if buffers[i] is None or buffers[i].size < m * width + 16:
            buffers[i] = np.empty(m * width + 16, dtype=np.uint8)

    def rows(a: int, b: int, i: int):
        return format_block(block[:, a:b], kinds, codes[:, a:b], text, text_ends,
                            buffers[i])

    if pool is None or m < 2:
        return [rows(0, m, 0)]
    h = m // 2
    return list(pool.map(rows, (0, h), (h, m), (0, 1)))
