"""float32 arithmetic that numpy and numba do not give exactly: the fused multiply-add, rounded once,
and the division by zero (div_f32: IEEE's infinity, where numba's `/` raises).

llvmpipe computes its viewport transform and its per-pixel attribute values with LLVM's fmuladd,
which this machine's FMA unit evaluates as one rounding of a * b + c. numpy has no fma, and
Python 3.11's math has none either, so it is emulated exactly in float64 (fma_f32; a helper, so the
fragment kernels inline the same body that plain Python runs; fma32 applies it to arrays).

Why it is exact: the float64 product of two float32s is exact (24 + 24 = 48 bits <= 53). s = p + c
in float64 is rounded, and TwoSum gives its error e exactly, so the exact sum is s + e. Rounding s to
float32 gives the rounding of s + e unless s lies exactly on a midpoint m between two float32s: there
|s - m| = 0 < |e| and e's sign decides the side (elsewhere |s - m| >= one float64 step > |e|, so s
and s + e round alike). The midpoint test compares s with the exact float64 mean of the two float32
neighbours (their sum and half are exact in float64). Overflow to infinity follows float32's.
"""

from __future__ import annotations

import numpy as np

from archsim.core.jit import helper, kernel


@helper
def fma_f32(a, b, c):
    """a * b + c rounded once to nearest-even float32 (float32 scalars in, a float32 out)."""
    p = np.float64(a) * np.float64(b)  # exact
    c64 = np.float64(c)
    s = p + c64
    bb = s - p
    e = (p - (s - bb)) + (c64 - bb)  # TwoSum: s + e == p + c exactly
    r = np.float32(s)
    r64 = np.float64(r)
    # the float32 neighbour of r on s's side; s on the midpoint between them: e decides
    # (no branches but the last: numba inlines this into per-fragment loops, cleanly so)
    other = np.nextafter(r, np.copysign(np.float32(np.inf), np.float32(s - r64)))
    o64 = np.float64(other)
    if (e != 0.0) & (s == (r64 + o64) / 2.0) & ((e > 0.0) == (o64 > r64)):
        return other
    return r


@helper
def div_f32(a, b):
    """a / b for float32 scalars as IEEE float32 divides (b = +-0 gives an infinity or NaN, as in
    llvmpipe's C): numba's `/` raises ZeroDivisionError on a zero divisor under its Python error
    model, its np.true_divide does not. The quotient is taken in float64 and rounded once to float32,
    which is the float32 quotient: a float64 quotient carries more than 2 * 24 + 2 bits, so the
    second rounding cannot move it (the known result for a single +, -, * or /)."""
    return np.float32(np.true_divide(np.float64(a), np.float64(b)))


@kernel
def _fma32_kernel(a, b, c, out):
    for i in range(out.shape[0]):
        out[i] = fma_f32(a[i], b[i], c[i])


def fma32(a, b, c) -> np.ndarray:
    """fma_f32 elementwise over float32 arrays (broadcast together; a 1-D float32 array out)."""
    full = np.broadcast_arrays(*(np.asarray(v, np.float32) for v in (a, b, c)))
    shape = full[0].shape
    a, b, c = (np.array(v, np.float32).ravel() for v in full)  # copies: broadcast views are read-only
    out = np.empty(a.size, np.float32)
    with np.errstate(over="ignore"):
        _fma32_kernel(a, b, c, out)
    return out.reshape(shape)
