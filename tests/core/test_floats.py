"""float32 helpers (archsim.core.floats): div_f32 is IEEE float32 division, a zero divisor included,
compiled and in plain Python."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, strategies as st

from archsim.core.floats import div_f32
from archsim.core.jit import kernel

f32 = st.floats(width=32, allow_nan=True, allow_infinity=True, allow_subnormal=True)


@kernel
def _divide(a, b, out):
    for i in range(a.shape[0]):
        out[i] = div_f32(a[i], b[i])


@given(st.lists(st.tuples(f32, f32), min_size=1, max_size=40))
@example([(1.0, 0.0), (1.0, -0.0), (-3.0, 0.0), (0.0, 0.0), (1.0, 1e-45), (3.4e38, 1e-38), (1.0, 3.0)])
def test_div_f32_is_numpys_float32_division_zero_divisors_included(pairs):
    # numpy's float32 array division is IEEE's, correctly rounded: the float64 route must round to it
    a, b = (np.array(col, np.float32) for col in zip(*pairs))
    with np.errstate(all="ignore"):
        want = a / b
        got = np.empty_like(a)
        _divide(a, b, got)  # compiled (numba's own `/` would raise ZeroDivisionError on a zero b)
        plain = np.array([div_f32(x, y) for x, y in zip(a, b)], np.float32)
    for out in (got, plain):
        assert out.dtype == np.float32
        np.testing.assert_array_equal(out, want)  # equal NaNs count as equal
        assert np.array_equal(np.signbit(out[~np.isnan(want)]), np.signbit(want[~np.isnan(want)]))
