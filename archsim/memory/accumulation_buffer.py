"""The accumulation buffer: its memory (4 components per pixel) and the operations on it.

What is modeled: the operations of the paper's section 3.2 (clear, add with weight, return with
scale) and those of IRIX acbuf(3G) and OpenGL 1.x glAccum (clear-accumulate, load, add, mult), on
every pixel of a box of the window. On the VGX they run in the image engines on the MultiBuffer
option's memory (pstech/17), and archsim/timing/pipeline.py times them there (or on the host, for the
base VGX's software accumulation); this is the functional model.

Two datapaths, chosen by accum.arithmetic:
- "fixed": integers only. An 8-bit colour c enters as c * one / 255, where `one` is the raw value of
  full white (255 * 2**colour_frac_bits with input_scale "shift", the largest positive value with
  "unorm"). ACCUMULATE adds R(c * W * one / (255 * 2**F)) where W = R(w * 2**F) is the weight in F =
  weight_frac_bits fixed point and R the configured rounding: one rounding per product, as a
  multiplier with a rounded output does. RETURN writes clamp(R(a * S * 255 / (one * 2**G)), 0, 255)
  with S = R(s * 2**G). Sums then wrap or saturate as accum.overflow says.
- "mesa-float32": Mesa's software path on an RGBA_SNORM16 buffer (src/mesa/main/accum.c), the same
  float32 operations in the same order, so that archsim and Mesa can be compared bit for bit.

The per-pixel work is integer kernels on the box; everything per operation (the weight's quantisation,
a 256-entry table of c -> operand, or with input_scale "shift" the product and biased shift that give
it, the return ratio) is computed once per operation, exactly, with Python integers and fractions.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from archsim.core.config import AccumConfig
from archsim.core.fixedpoint import (ROUNDING_CODE, FixedFormat, Overflow, Rounding, fit_code, round_div,
                                     round_div_fast, round_fraction, round_shift_biased, shift_bias)
from archsim.memory.framebuffer import Box
from archsim.core import jit
from archsim.core.jit import helper, kernel
from archsim.core.stats import MemoryTraffic, WorkRecord, counter

COLOUR_LEVELS = np.arange(256, dtype=np.int64)


@dataclass
class AccumulationWork(WorkRecord):
    clear_ops: int = counter("ops", "CLEAR operations")
    clear_pixels: int = counter("pixels", "pixels cleared")
    accumulate_ops: int = counter("ops", "ACCUMULATE operations (add the read buffer times a weight)")
    accumulate_pixels: int = counter("pixels", "pixels accumulated (read colour, read-modify-write accumulation)")
    clear_accumulate_ops: int = counter("ops", "CLEAR_ACCUMULATE operations")
    clear_accumulate_pixels: int = counter("pixels", "pixels clear-accumulated (read colour, write accumulation)")
    load_ops: int = counter("ops", "LOAD operations")
    load_pixels: int = counter("pixels", "pixels loaded (read colour, write accumulation)")
    add_ops: int = counter("ops", "ADD operations (add a constant)")
    add_pixels: int = counter("pixels", "pixels with a constant added")
    mult_ops: int = counter("ops", "MULT operations (multiply by a constant)")
    mult_pixels: int = counter("pixels", "pixels multiplied")
    return_ops: int = counter("ops", "RETURN operations (scaled, clamped write to the draw buffer)")
    return_pixels: int = counter("pixels", "pixels returned")
    convolve_ops: int = counter("ops", "ACCUMULATE of the read buffer convolved by a 3x3 kernel (accum_convolve)")
    convolve_pixels: int = counter("pixels", "pixels accumulated through the 3x3 convolution")
    values_clamped: int = counter("ops", "operations whose weight or scale was clamped to the configured range")
    overflow_components: int = counter("components", "component results outside the range, wrapped or saturated")


def _cvtt_int32(x) -> np.ndarray:
    """C's float-to-integer cast as x86-64 compilers emit it (cvttss2si): truncate toward zero;
    NaN and values outside int32 become INT32_MIN."""
    x = np.asarray(x, dtype=np.float32)
    ok = np.isfinite(x) & (x < np.float32(2.0**31)) & (x >= np.float32(-(2.0**31)))
    out = np.full(x.shape, -(2**31), dtype=np.int64)
    out[ok] = np.trunc(x[ok].astype(np.float64)).astype(np.int64)
    return out


class FixedArithmetic:
    """The integer datapath (IRIX acbuf semantics and the paper's format; see the module docstring)."""

    def __init__(self, cfg: AccumConfig):
        self.cfg = cfg
        self.rounding = Rounding(cfg.rounding)
        frac = cfg.colour_frac_bits if cfg.input_scale == "shift" else 0
        self.fmt = FixedFormat(cfg.bits, frac, cfg.signed, self.rounding, Overflow(cfg.overflow))
        self.one = (255 << cfg.colour_frac_bits) if cfg.input_scale == "shift" else self.fmt.hi
        self._tables: dict[float, tuple[np.ndarray, bool]] = {}
        self._shifted: dict[float, ShiftedOperands] = {}

    def weight(self, w: float) -> tuple[int, bool]:
        """The weight in weight_frac_bits fixed point (rounded), after clamping to the configured range."""
        wc = min(max(w, self.cfg.weight_min), self.cfg.weight_max)
        return round_fraction(Fraction(wc) * (1 << self.cfg.weight_frac_bits), self.rounding), wc != w

    def operand_table(self, w: float) -> tuple[np.ndarray, bool]:
        """Raw operand for every colour byte 0..255 at weight w, before the overflow rule (kept per
        weight: a run uses a few, once per pass each; the table is shared, read it only)."""
        if w not in self._tables:
            self._tables[w] = self._operand_table(w)
        return self._tables[w]

    def _operand_table(self, w: float) -> tuple[np.ndarray, bool]:
        return self.operands(np.arange(256), w)

    def shifted_operands(self, w: float) -> ShiftedOperands | None:
        """operand_table(w) as a product and a shift, where input_scale is "shift" (None elsewhere): full
        white is then one = 255 2**colour_frac_bits, so the table's c W one / (255 2**F) is c K / 2**F
        with K = W 2**colour_frac_bits, and its rounding by R one biased shift (fixedpoint.shift_bias),
        which add_shifted computes per component with no table (kept per weight, as the tables)."""
        if self.cfg.input_scale != "shift":
            return None
        if w not in self._shifted:
            wi, clamped = self.weight(w)
            K, F = wi << self.cfg.colour_frac_bits, self.cfg.weight_frac_bits
            add, neg, odd = shift_bias(F, ROUNDING_CODE[self.rounding])
            # (neg acts on a negative product only, c K < 0: with K >= 0 it never does)
            self._shifted[w] = ShiftedOperands(K >> F, K & ((1 << F) - 1), F, add, neg if K < 0 else 0, odd,
                                               (255 * abs(K) >> F) + 1, clamped)
        return self._shifted[w]

    def operands(self, colours: np.ndarray, w: float) -> tuple[np.ndarray, bool]:
        """Raw operands of the given colour bytes at weight w (operand_table, for a few colours)."""
        wi, clamped = self.weight(w)
        den = 255 << self.cfg.weight_frac_bits
        # Python ints (an object array): c * W * one reaches 2**68 for 32-bit buffers, past int64.
        table = round_div(np.asarray(colours).astype(object) * (wi * self.one), den, self.rounding)
        return table.astype(np.int64), clamped

    def constant(self, v: float) -> int:
        """A value in colour units (1.0 = full white) as a raw component, before the overflow rule."""
        return round_fraction(Fraction(v) * self.one, self.rounding)

    def clear_value(self, v: float) -> int:
        # glClearAccum clamps to [-1, 1]; acbuf's CLEAR clamps to the buffer's range. Both, then.
        return min(max(self.constant(min(max(v, -1.0), 1.0)), self.fmt.lo), self.fmt.hi)

    def mult(self, raw: np.ndarray, v: float) -> tuple[np.ndarray, bool]:
        vi, clamped = self.weight(v)
        # Headroom: |raw| < 2**32 and |vi| <= 256 * 2**20 = 2**28, so |raw * vi| < 2**60.
        return round_div(raw * vi, 1 << self.cfg.weight_frac_bits, self.rounding), clamped

    def return_bytes(self, raw: np.ndarray, s: float) -> tuple[np.ndarray, bool]:
        """The raw components (any shape, last axis the 4 components) returned at scale s as bytes."""
        sc = min(max(s, self.cfg.scale_min), self.cfg.scale_max)
        si = round_fraction(Fraction(sc) * (1 << self.cfg.scale_frac_bits), self.rounding)
        if si == 0:
            return np.zeros(raw.shape, np.uint8), sc != s
        ratio = Fraction(255 * si, self.one << self.cfg.scale_frac_bits)
        p, q = ratio.numerator, ratio.denominator  # q > 0; p has the scale's sign
        # Any raw with raw * p >= 256 q returns >= 256 and clamps to 255, any raw with raw * p <= 0
        # returns <= 0 and clamps to 0: clipping raw to that range first changes no result and bounds
        # the product: |raw * p| <= 256 q + |p|, with q <= 2**32 * 2**20 and |p| <= 255 * 2**16 * 2**20,
        # below 2**61.
        cap = -((-256 * q) // abs(p))
        # (q <= 2**52 and |p| < 2**44: int64 arguments, and what return_operands' division takes)
        flat = np.ascontiguousarray(raw, np.int64).reshape(-1)
        out = np.empty(flat.shape, np.uint8)
        code = ROUNDING_CODE[self.rounding]
        if q & (q - 1) == 0:  # a power of two (input_scale "shift": one's 255 cancels): a biased shift
            shift = q.bit_length() - 1
            add, neg, odd = shift_bias(shift, code)
            jit.run_split(lambda a, b: return_shifted(flat[a:b], out[a:b], p, cap, shift, add, neg, odd),
                          flat.shape[0])
        else:
            jit.run_split(lambda a, b: return_operands(flat[a:b], out[a:b], p, q, cap, code), flat.shape[0])
        return out.reshape(raw.shape), sc != s


class MesaFloat32Arithmetic:
    """Mesa's float32 code path on an RGBA_SNORM16 accumulation buffer.

    Source: Mesa 22.3.6 (Debian bookworm's libosmesa6) src/mesa/main/accum.c, with the RGBA8 unpack
    and pack of src/util/u_math.h; the same in llvmpipe and softpipe, since the operations run in core
    Mesa on a malloc'd renderbuffer. Every float operation is float32 in C's order (SSE, no FMA).
    Checked against OSMesa readbacks (llvmpipe and softpipe gave the same bytes): every byte of 677
    recorded reads is reproduced (tests/memory/test_accumulation_mesa.py replays them). Mesa clamps neither
    weights nor scales, so neither does this.
    """

    INV255 = np.float32(1.0) / np.float32(255.0)  # ubyte_to_float: (float) ub * (1.0f / 255.0f)

    def __init__(self, cfg: AccumConfig):
        self.cfg = cfg
        self.fmt = FixedFormat(16, 0, True, Rounding.TRUNCATE, Overflow.WRAP)
        self.one = 32767
        self.unorm8_to_float = (COLOUR_LEVELS.astype(np.float32) * self.INV255).astype(np.float32)

    def operand_table(self, w: float) -> tuple[np.ndarray, bool]:
        scale = np.float32(np.float32(w) * np.float32(32767.0))  # GLfloat scale = value * 32767.0f
        # (GLshort) (rgba * scale): the int32 is returned unwrapped; storing the sum wraps it to 16 bits,
        # which equals wrapping operand and sum separately (both are reductions modulo 2**16), and
        # lets the store count the overflow.
        return _cvtt_int32(self.unorm8_to_float * scale), False

    def shifted_operands(self, w: float) -> None:
        return None  # (float32 products: the table alone)

    def constant(self, v: float) -> int:
        return int(_cvtt_int32(np.float32(v) * np.float32(32767.0)))  # (GLshort) (value * 32767.0f), wrapped on store

    def clear_value(self, v: float) -> int:
        # glClearAccum: CLAMP(v, -1, 1); clear: FLOAT_TO_SHORT(X) = ((((GLint) (65535.0F * (X))) - 1) / 2)
        # with C's integer division (toward zero) -- a different scale from ACCUM's 32767.
        v = np.float32(min(max(np.float32(v), np.float32(-1.0)), np.float32(1.0)))
        i = int(_cvtt_int32(np.float32(65535.0) * v)) - 1
        # i lies in [-65536, 65534], so the quotient fits a GLshort without wrapping.
        return abs(i) // 2 * (1 if i >= 0 else -1)

    def mult(self, raw: np.ndarray, v: float) -> tuple[np.ndarray, bool]:
        product = raw.astype(np.float32) * np.float32(v)  # (GLshort) (acc[i] * value)
        return _cvtt_int32(product), False  # wrapped to GLshort on store

    def return_bytes(self, raw: np.ndarray, s: float) -> tuple[np.ndarray, bool]:
        scale = np.float32(np.float32(s) / np.float32(32767.0))  # GLfloat scale = value / 32767.0f
        f = (raw.astype(np.float32) * scale).astype(np.float32)
        # float_to_ubyte: 0 unless f > 0, 255 from f >= 1, else the "+ 32768.0f" trick, which equals
        # round-half-even of f32(f * 255) on [0, 1] (checked over every float32 there).
        inner = np.clip(f, np.float32(0.0), np.float32(1.0)) * np.float32(255.0)
        out = np.rint(inner.astype(np.float32)).astype(np.int64)
        out = np.where(f >= np.float32(1.0), 255, np.where(f > np.float32(0.0), out, 0))
        return out.astype(np.uint8), False


@dataclass(frozen=True)
class ShiftedOperands:
    """A weight's operands R(c K / 2**shift) for the colour bytes c, K = kh 2**shift + kl with 0 <= kl <
    2**shift, R the biased shift (add, neg, odd) of fixedpoint.shift_bias (neg 0 when K >= 0); reach
    bounds |operand| for every byte; clamped: the weight was clamped (FixedArithmetic.shifted_operands)."""

    kh: int
    kl: int
    shift: int
    add: int
    neg: int
    odd: int
    reach: int
    clamped: bool


@helper
def shifted_operand(c, kh, kl, shift, add, neg, odd):
    """R(c K / 2**shift) for a colour byte c (ShiftedOperands' terms): with c K = c kh 2**shift + c kl,
    fixedpoint.round_shift_biased's (c K + bias) >> shift is c kh + ((c kl + bias) >> shift), the
    floor quotient (whose parity odd reads) c kh + (c kl >> shift), and c K < 0 exactly when c > 0 and
    neg is on (K < 0). Headroom: c kl + bias < 2**8 2**20 + 2**20 and |c kh| < 2**8 |K|, int64."""
    low = c * kl
    return c * kh + ((low + add + neg * (c > 0) + odd * ((c * kh + (low >> shift)) & 1)) >> shift)


# shifted_operand at each of add_shifted's loops (jit.helper_copies)
_operand_plain, _operand_neg, _operand_odd = jit.helper_copies(shifted_operand, "operand_plain", "operand_neg",
                                                              "operand_odd")


@kernel
def add_shifted(memory, y0, x0, colour, r0, r1, kh, kl, shift, add, neg, odd, accumulate, lo, hi, bits, saturate):
    """add_operands for rows r0..r1 of a box of `colour` ((h, w, 4) C-ordered, the box at (x0, y0) of
    the int32 memory) by ShiftedOperands' arithmetic in place of the table: memory = fit((memory if
    accumulate else 0) + shifted_operand(c)) per component; returns the overflow count. A row's
    components are one run in memory, each rounding term present has a loop of its own (the others
    constant zeros) and the sums are fitted in a second loop over the rows that overflow, so that the
    compiler vectorises the first loop, where the table's look-ups and the fit's branch kept
    add_operands scalar (a 512x512 ACCUMULATE, about 1.0 -> 0.5 ms). The terms come as int32 (as int64
    the loop took 0.77 ms); numba's arithmetic on them is int64, so no intermediate value wraps.

    Headroom: the caller checks max(-lo, hi) + reach < 2**31, so every sum fits the int32 memory
    before its fit (and every term fits int32)."""
    w = colour.shape[1]
    over = 0
    for r in range(r0, r1):
        m = memory[y0 + r, x0:x0 + w].reshape(-1)
        c = colour[r].reshape(-1)
        n = m.shape[0]
        row = 0
        if odd != 0:
            for i in range(n):
                v = _operand_odd(np.int64(c[i]), kh, kl, shift, add, 0, odd) + accumulate * np.int64(m[i])
                row += (v < lo) | (v > hi)
                m[i] = v
        elif neg != 0:
            for i in range(n):
                v = _operand_neg(np.int64(c[i]), kh, kl, shift, add, neg, 0) + accumulate * np.int64(m[i])
                row += (v < lo) | (v > hi)
                m[i] = v
        else:
            for i in range(n):
                v = _operand_plain(np.int64(c[i]), kh, kl, shift, add, 0, 0) + accumulate * np.int64(m[i])
                row += (v < lo) | (v > hi)
                m[i] = v
        if row:
            for i in range(n):
                if m[i] < lo or m[i] > hi:
                    m[i] = fit_code(np.int64(m[i]), lo, hi, bits, saturate)
            over += row
    return over


@kernel
def add_operands(memory, colour, table, add, lo, hi, bits, saturate):
    """memory = fit((memory if add else 0) + table[colour]) per component; returns the overflow count.
    Rows are independent: a large box's run in chunks of rows side by side (_by_rows).

    Headroom: |memory| < 2**32 and |table| <= 255 * 256 * one < 2**48, so the sum fits int64.
    """
    over = 0
    for y in range(colour.shape[0]):
        for x in range(colour.shape[1]):
            for c in range(4):
                v = table[colour[y, x, c]]
                if add:
                    v += memory[y, x, c]
                if v < lo or v > hi:
                    over += 1
                    v = fit_code(v, lo, hi, bits, saturate)
                memory[y, x, c] = v
    return over


@kernel
def convolve_operands(memory, padded, tables, lo, hi, bits, saturate):
    """memory += sum over the 9 taps t of tables[t][padded[y + j, x + i]] per component, then fit;
    returns the overflow count. padded is the read colour with a one-pixel border; tap t = 3 j + i.
    Rows are independent (_by_rows).

    Headroom: each table entry is below 2**48 in magnitude (add_operands), so 9 of them plus |memory|
    < 2**32 stay below 2**52."""
    over = 0
    for y in range(memory.shape[0]):
        for x in range(memory.shape[1]):
            for c in range(4):
                v = memory[y, x, c]
                for j in range(3):
                    for i in range(3):
                        v += tables[3 * j + i, padded[y + j, x + i, c]]
                if v < lo or v > hi:
                    over += 1
                    v = fit_code(v, lo, hi, bits, saturate)
                memory[y, x, c] = v
    return over


@helper
def return_clip(a, p, cap):
    """A raw component clipped to [0, cap] for a positive scale ratio p, to [-cap, 0] for a negative one:
    RETURN's byte is the same (FixedArithmetic.return_bytes' cap), and |a p| is bounded."""
    return min(max(a, 0), cap) if p > 0 else min(max(a, -cap), 0)


@kernel
def return_operands(raw, out, p, q, cap, code):
    """out = clamp(R(clip(raw) * p / q), 0, 255) per component, R the rounding `code`: RETURN's bytes
    at the scale ratio p / q (FixedArithmetic.return_bytes). raw is clipped to [0, cap] (p > 0) or
    [-cap, 0] first, which changes no byte and bounds the product: |raw p| <= 256 q + |p| < 2**61
    with q <= 2**52, inside round_div_fast's bounds (|num| < 2**62, 0 < den < 2**53); the quotient is
    below 2**9, so its float estimate decides every division (no int64 division). raw and out are
    flat (every component of the box); components are independent (jit.run_split)."""
    for i in range(raw.shape[0]):
        v = round_div_fast(return_clip(raw[i], p, cap) * p, q, code)
        out[i] = min(max(v, 0), 255)


@kernel
def return_shifted(raw, out, p, cap, shift, add, neg, odd):
    """return_operands where the ratio's denominator is 2**shift: R(clip(raw) p / 2**shift) as one
    biased shift (fixedpoint.round_shift_biased with shift_bias's add, neg, odd), no division, which
    the compiler vectorises (a 512x512 RETURN's components on one thread, the two kernels in turns:
    10.3 -> 1.35 ms). The same clip and its bound: |raw p| <= 2**(shift + 8) + |p| < 2**61, and the
    bias is below 2**shift."""
    for i in range(raw.shape[0]):
        v = round_shift_biased(return_clip(raw[i], p, cap) * p, shift, add, neg, odd)
        out[i] = min(max(v, 0), 255)


def _by_rows(memory: np.ndarray, call) -> int:
    """call(a, b) over chunks of the box's rows [a, b), side by side (jit.run_split, a row's work its
    components); the overflow counts added."""
    rows = memory.shape[0]
    return sum(int(n) for n in jit.run_split(call, rows, item_work=memory[0].size if rows else 0))


ARITHMETIC = {"fixed": FixedArithmetic, "mesa-float32": MesaFloat32Arithmetic}


class AccumulationBuffer:
    """Accumulation memory for a window and the operations of the accumulation unit."""

    def __init__(self, cfg: AccumConfig, width: int, height: int, traffic: MemoryTraffic):
        self.cfg = cfg
        self.arith = ARITHMETIC[cfg.arithmetic](cfg)
        self.fmt: FixedFormat = self.arith.fmt
        # int32 storage when every raw value fits (all presets but unsigned 32-bit): half the memory
        # traffic of ACCUMULATE; values are read out as int64 (_read) before any arithmetic on them
        fits32 = self.fmt.lo >= -(1 << 31) and self.fmt.hi < (1 << 31)
        self.memory = np.zeros((height, width, 4), dtype=np.int32 if fits32 else np.int64)
        self.bytes_per_pixel = 4 * cfg.bits // 8
        self.traffic = traffic
        self.work = AccumulationWork()

    def _store(self, box: Box, raw: np.ndarray) -> None:
        over = self.fmt.overflows(raw)
        self.work.overflow_components += int(np.count_nonzero(over))
        self.memory[box.slices] = self.fmt.fit(raw) if over.any() else raw
        self.traffic.write("accum", box.pixels * self.bytes_per_pixel)

    def _read(self, box: Box) -> np.ndarray:
        self.traffic.read("accum", box.pixels * self.bytes_per_pixel)
        return self.memory[box.slices].astype(np.int64)

    def _count(self, op: str, box: Box, clamped: bool = False) -> None:
        setattr(self.work, f"{op}_ops", getattr(self.work, f"{op}_ops") + 1)
        setattr(self.work, f"{op}_pixels", getattr(self.work, f"{op}_pixels") + box.pixels)
        self.work.values_clamped += int(clamped)

    def clear(self, box: Box, rgba: tuple[float, float, float, float]) -> None:
        """Set every component to its clear value (clamped to [-1, 1] and to the buffer's range)."""
        value = np.array([self.arith.clear_value(v) for v in rgba], dtype=np.int64)
        self.memory[box.slices] = value
        self.traffic.write("accum", box.pixels * self.bytes_per_pixel)
        self._count("clear", box)

    def _add_operands(self, box: Box, colour: np.ndarray, weight: float, add: bool) -> bool:
        fmt = self.fmt
        mem, saturate = self.memory[box.slices], fmt.overflow is Overflow.SATURATE
        shifted = self.arith.shifted_operands(weight) if self.memory.dtype == np.int32 else None
        if shifted is not None and max(-fmt.lo, fmt.hi) + shifted.reach < 1 << 31:  # (add_shifted's headroom)
            clamped = shifted.clamped
            colour = np.ascontiguousarray(colour)  # (a box narrower than the window: its rows, copied)
            terms = [np.int32(v) for v in (shifted.kh, shifted.kl, shifted.shift, shifted.add, shifted.neg,
                                           shifted.odd, add, fmt.lo, fmt.hi, fmt.bits)]
            self.work.overflow_components += _by_rows(mem, lambda a, b: add_shifted(
                self.memory, box.y0, box.x0, colour, a, b, *terms, saturate))
        else:
            table, clamped = self.arith.operand_table(weight)
            self.work.overflow_components += _by_rows(mem, lambda a, b: add_operands(
                mem[a:b], colour[a:b], table, add, fmt.lo, fmt.hi, fmt.bits, saturate))
        if add:
            self.traffic.read("accum", box.pixels * self.bytes_per_pixel)
        self.traffic.write("accum", box.pixels * self.bytes_per_pixel)
        return clamped

    def accumulate(self, box: Box, colour: np.ndarray, weight: float) -> None:
        """acc += colour * weight for the box (colour: uint8 h x w x 4 read from the read buffer)."""
        self._count("accumulate", box, self._add_operands(box, colour, weight, add=True))

    def load(self, box: Box, colour: np.ndarray, weight: float, op: str = "load") -> None:
        """acc = colour * weight (LOAD; CLEAR_ACCUMULATE is the same write without a read of acc)."""
        self._count(op, box, self._add_operands(box, colour, weight, add=False))

    def clear_accumulate(self, box: Box, colour: np.ndarray, weight: float) -> None:
        # acbuf's fused CLEAR (to zero) + ACCUMULATE: 0 + operand, the same as LOAD.
        self.load(box, colour, weight, op="clear_accumulate")

    def accumulate_convolved(self, box: Box, padded: np.ndarray, kernel) -> None:
        """acc += the read colour convolved by the 3x3 kernel (kernel[3 j + i] weighs the pixel at
        (x + i - 1, y + j - 1); padded: the colour of the box with a one-pixel border, uint8 (h+2) x
        (w+2) x 4). Each tap is a product with its own rounding, as ACCUMULATE's (operand_table), and
        the 9 rounded products are added exactly: the result is within 9/2 LSB of the exact sum with
        a nearest rounding. Only the fixed datapath has it (Mesa has no convolution in accum.c)."""
        if not isinstance(self.arith, FixedArithmetic):
            raise ValueError("accum_convolve: the mesa-float32 arithmetic has no convolution (Mesa's accum.c "
                             "has none to follow); use a fixed preset such as vgx")
        tables, clamped = zip(*(self.arith.operand_table(float(k)) for k in kernel))
        fmt = self.fmt
        mem, padded, tables = self.memory[box.slices], np.ascontiguousarray(padded), np.stack(tables)
        saturate = fmt.overflow is Overflow.SATURATE
        self.work.overflow_components += _by_rows(mem, lambda a, b: convolve_operands(
            mem[a:b], padded[a:b + 2], tables, fmt.lo, fmt.hi, fmt.bits, saturate))
        self.traffic.read("accum", box.pixels * self.bytes_per_pixel)
        self.traffic.write("accum", box.pixels * self.bytes_per_pixel)
        self._count("convolve", box, any(clamped))

    def add(self, box: Box, value: float) -> None:
        self._store(box, self._read(box) + self.arith.constant(value))
        self._count("add", box)

    def mult(self, box: Box, value: float) -> None:
        raw, clamped = self.arith.mult(self._read(box), value)
        self._store(box, raw)
        self._count("mult", box, clamped)

    def return_(self, box: Box, scale: float) -> np.ndarray:
        """The box's components times scale, rounded and clamped to 0..255 (uint8 h x w x 4)."""
        out, clamped = self.arith.return_bytes(self._read(box), scale)
        self._count("return", box, clamped)
        return out
