"""Fixed-point formats: exact rounding, overflow rules, format checks."""

from fractions import Fraction
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from archsim.core.errors import FixedPointError
from archsim.core.fixedpoint import (DIV_F64_QUOTIENT_BITS, SCALED_F64_MARGIN, SCALED_F64_QUOTIENT,
                                     SCALED_F64_QUOTIENT_BITS, Fixed, FixedFormat, Overflow, Rounding,
                                     floor_divmod_f64, round_div, round_div_fast,
                                     round_fraction, round_scaled_div, round_scaled_div_f64, round_scaled_div_fast,
                                     round_scaled_float, round_shift_biased, shift_bias)
from archsim.core.jit import kernel


def reference_round(x: Fraction, mode: Rounding) -> int:
    """Rounding written from the definitions, on exact rationals."""
    fl = math.floor(x)
    d = x - fl
    if mode is Rounding.FLOOR:
        return fl
    if mode is Rounding.TRUNCATE:
        return fl if x >= 0 else math.ceil(x)
    if d != Fraction(1, 2):
        return fl + (d > Fraction(1, 2))
    if mode is Rounding.NEAREST_UP:
        return fl + 1
    if mode is Rounding.NEAREST_AWAY:
        return fl + 1 if x > 0 else fl
    return fl + (fl % 2)  # NEAREST_EVEN


modes = st.sampled_from(list(Rounding))


@given(st.integers(-(2**62), 2**62), st.integers(1, 2**40), modes)
def test_round_div_matches_definition_on_python_ints(num, den, mode):
    assert round_div(num, den, mode) == reference_round(Fraction(num, den), mode)


@given(st.lists(st.integers(-(2**50), 2**50), min_size=1, max_size=20), st.integers(1, 2**12), modes)
def test_round_div_on_int64_arrays_equals_python_ints(nums, den, mode):
    got = round_div(np.array(nums, dtype=np.int64), den, mode)
    assert got.dtype == np.int64
    assert got.tolist() == [reference_round(Fraction(n, den), mode) for n in nums]


@given(st.floats(-1e6, 1e6, allow_nan=False), st.integers(0, 24), modes)
def test_round_scaled_float_is_exact(x, frac, mode):
    assert int(round_scaled_float(np.array([x]), frac, mode)[0]) == reference_round(Fraction(x) * 2**frac, mode)


def test_ties_follow_the_named_rule():
    halves = np.array([-5, -3, -1, 1, 3, 5], dtype=np.int64)  # -2.5 .. 2.5 in halves
    want = {Rounding.NEAREST_EVEN: [-2, -2, 0, 0, 2, 2], Rounding.NEAREST_AWAY: [-3, -2, -1, 1, 2, 3],
            Rounding.NEAREST_UP: [-2, -1, 0, 1, 2, 3], Rounding.TRUNCATE: [-2, -1, 0, 0, 1, 2],
            Rounding.FLOOR: [-3, -2, -1, 0, 1, 2]}
    for mode, expected in want.items():
        assert round_div(halves, 2, mode).tolist() == expected, mode


@given(st.fractions(), modes)
def test_symmetric_roundings_commute_with_negation(x, mode):
    if mode.symmetric:
        assert round_fraction(-x, mode) == -round_fraction(x, mode)


def test_asymmetric_roundings_do_not_commute_with_negation():
    for mode in (Rounding.FLOOR, Rounding.NEAREST_UP):
        assert not mode.symmetric
        assert round_fraction(Fraction(-1, 2), mode) != -round_fraction(Fraction(1, 2), mode)


@given(st.fractions(), modes)
def test_rounding_error_within_stated_bound(x, mode):
    err = abs(round_fraction(x, mode) - x)
    assert err <= mode.max_error


formats = st.builds(FixedFormat, st.integers(2, 40), st.integers(0, 20), st.booleans(), modes,
                    st.sampled_from(list(Overflow)))


@given(formats, st.lists(st.integers(-(2**45), 2**45), min_size=1, max_size=30))
def test_fit_brings_values_into_range(fmt, raws):
    raw = np.array(raws, dtype=np.int64)
    out = fmt.fit(raw)
    assert np.all((out >= fmt.lo) & (out <= fmt.hi))
    inside = ~fmt.overflows(raw)
    assert np.array_equal(out[inside], raw[inside])  # in-range values are untouched
    if fmt.overflow is Overflow.WRAP:
        assert np.all((out - raw) % (1 << fmt.bits) == 0)  # congruent modulo 2**bits
    else:
        assert np.all(out[raw > fmt.hi] == fmt.hi) and np.all(out[raw < fmt.lo] == fmt.lo)
    assert [fmt.fit_int(r) for r in raws] == out.tolist()


def test_format_limits():
    s16 = FixedFormat(16, 0, True)
    u16 = FixedFormat(16, 0, False)
    assert (s16.lo, s16.hi, u16.lo, u16.hi) == (-32768, 32767, 0, 65535)
    with pytest.raises(FixedPointError, match="1..62 bits"):
        FixedFormat(63, 0, True)
    with pytest.raises(FixedPointError, match="fraction bits"):
        FixedFormat(16, -1, True)


def test_mixing_formats_is_an_error():
    a = FixedFormat(16, 8, True).from_float(np.array([1.5]))
    b = FixedFormat(16, 4, True).from_float(np.array([1.5]))
    with pytest.raises(FixedPointError, match=r"different formats: s16\.8 .* and s16\.4"):
        a + b
    with pytest.raises(FixedPointError, match="plain int"):
        a + 1
    assert (a + a).to_float().tolist() == [3.0]


@given(st.integers(-(2**20), 2**20), st.integers(0, 12), st.integers(0, 12), modes)
def test_conversion_between_formats_names_its_rounding(raw, frac_a, frac_b, mode):
    a = Fixed(FixedFormat(40, frac_a, True, overflow=Overflow.SATURATE), [raw])
    b = a.to(FixedFormat(40, frac_b, True, overflow=Overflow.SATURATE), mode)
    assert int(b.raw[0]) == reference_round(Fraction(raw, 2**frac_a) * 2**frac_b, mode)


def test_wrap_and_saturate_on_add():
    wrap = FixedFormat(8, 0, True, overflow=Overflow.WRAP)
    sat = FixedFormat(8, 0, True, overflow=Overflow.SATURATE)
    assert (Fixed(wrap, [100]) + Fixed(wrap, [100])).raw.tolist() == [-56]
    assert (Fixed(sat, [100]) + Fixed(sat, [100])).raw.tolist() == [127]
    assert (Fixed(sat, [-100]) - Fixed(sat, [100])).raw.tolist() == [-128]


def test_unrepresentable_float_is_an_error():
    with pytest.raises(FixedPointError, match="exactly"):
        round_scaled_float(np.array([np.nan]), 0, Rounding.FLOOR)
    with pytest.raises(FixedPointError, match="exactly"):
        round_scaled_float(np.array([2.0**60]), 0, Rounding.FLOOR)


@given(st.integers(-(2**46), 2**46), st.integers(1, 2**35 - 1), st.integers(0, 16), modes)
def test_round_scaled_div_is_the_exact_rounding(num, den, shift, mode):
    want = reference_round(Fraction(num * 2**shift, den), mode)
    assert int(round_scaled_div(np.array([num]), np.array([den]), shift, mode)[0]) == want
    assert round_scaled_div(num, den, shift, mode) == want  # the same body on Python ints


def test_rounding_helpers_compile_into_kernels():
    from archsim.core.fixedpoint import ROUNDING_CODE, round_div_code, round_scaled_div_code
    from archsim.core.jit import kernel

    @kernel
    def both(nums, den, shift, code, out):
        for i in range(nums.shape[0]):
            out[i, 0] = round_div_code(nums[i], den, code)
            out[i, 1] = round_scaled_div_code(nums[i], den, shift, code)

    nums = np.arange(-40, 41, dtype=np.int64)
    for mode, code in ROUNDING_CODE.items():
        out = np.zeros((nums.size, 2), np.int64)
        both(nums, 6, 3, code, out)
        assert out[:, 0].tolist() == [reference_round(Fraction(int(n), 6), mode) for n in nums]
        assert out[:, 1].tolist() == [reference_round(Fraction(int(n) * 8, 6), mode) for n in nums]


@kernel
def _f64_divisions(nums, dens, out):
    """floor_divmod_f64 on (num, den) pairs, as the Area Engine's edge walk calls it."""
    for i in range(nums.shape[0]):
        q, r = floor_divmod_f64(nums[i], dens[i])
        out[i, 0] = q
        out[i, 1] = r


# floor_divmod_f64's bounds: |num| < 2**62, 0 < den < 2**53, |num / den| < 2**50
QUOTIENT_F64 = 2**DIV_F64_QUOTIENT_BITS
DEN_F64 = 2**53 - 1


def _check_f64_divisions(pairs):
    nums = np.array([n for n, _ in pairs], np.int64)
    dens = np.array([d for _, d in pairs], np.int64)
    out = np.zeros((len(pairs), 2), np.int64)
    _f64_divisions(nums, dens, out)
    for (num, den), row in zip(pairs, out.tolist()):
        assert abs(num) < 2**62 and abs(Fraction(num, den)) < QUOTIENT_F64  # the bounds themselves
        assert row == list(divmod(num, den)), (num, den)


def _in_bounds(k, den, off):
    """k den + off brought inside the bounds (|num| < 2**62, quotient below 2**50)."""
    return max(-(2**62) + 1, min(2**62 - 1, k * den + off)), den


pair_near = st.builds(_in_bounds, st.integers(-(QUOTIENT_F64 - 1), QUOTIENT_F64 - 1), st.integers(1, DEN_F64),
                      st.integers(-2, 2)).filter(lambda p: abs(Fraction(*p)) < QUOTIENT_F64)
pair_edge = st.tuples(st.integers(-(2**44) + 1, 2**44 - 1), st.integers(1, 2**29 - 1))  # the edge walk's


@given(st.lists(st.one_of(pair_near, pair_edge), min_size=1, max_size=40))
def test_float_estimated_division_is_exact(pairs):
    """floor_divmod_f64 is Python's divmod within its bounds: quotients up to 2**50, near-multiples
    (where a float estimate lands on the wrong side of an integer) and the edge walk's operands."""
    _check_f64_divisions(pairs)


def test_float_estimated_division_at_its_bounds():
    pairs = [(k * d + off, d) for d in (1, 3, 2**35 - 1, 2**52 + 1, DEN_F64)
             for k in (QUOTIENT_F64 - 1, -QUOTIENT_F64 + 1, 2**49 + 1, 2**24 - 1, 0, 1, -1) for off in (-1, 0, 1)]
    # multiples of odd denominators with numerators past 2**53, where the estimate's floor lands one
    # below (k den) or above (k den - 1) the true quotient
    rng = np.random.default_rng(7)
    for den in (2**35 - 1, 2**31 + 11, 2**40 + 3, 12345679):
        for k in rng.integers(2**54 // den + 1, min(2**62 // den, QUOTIENT_F64), 200):
            pairs += [(int(k) * den + off, den) for off in (-1, 0, 1)]
    pairs = [(n, d) for n, d in pairs if abs(n) < 2**62 and abs(Fraction(n, d)) < QUOTIENT_F64]
    estimate = [int(np.floor(np.float64(n) / np.float64(d))) - n // d for n, d in pairs]
    assert estimate.count(-1) > 10 and estimate.count(1) > 10  # both corrections are needed here
    _check_f64_divisions(pairs)


@kernel
def _scaled_f64(nums, dens, shifts, code, out):
    """round_scaled_div_f64 on (num, den, shift) triples, as the Area Engine's start values call it."""
    for i in range(nums.shape[0]):
        out[i] = round_scaled_div_f64(nums[i], dens[i], shifts[i], code)


def _near(q, den, shift, off):
    """A numerator whose num 2**shift / den lies within a few 2**-shift of the integer q (where a float
    estimate's floor may land on the wrong side), inside round_scaled_div_code's bounds."""
    num = -((-q * den) >> shift) + off  # ceil(q den / 2**shift) + off
    return max(-(2**62) + 1, min(2**62 - 1, num)), den, shift


def _tie(q, odd, shift):
    """num 2**shift / den = q + 1/2 exactly: den = odd 2**(shift + 1), num = (2 q + 1) odd."""
    return (2 * q + 1) * odd, odd << (shift + 1), shift


quotients = st.one_of(st.integers(-(2**40) + 2, 2**40 - 2), st.integers(-64, 64),
                      st.sampled_from([2**40 - 2, -(2**40) + 2, 2**39, 0, 1, -1]))
triple_near = st.builds(_near, quotients, st.integers(1, 2**35 - 1), st.integers(0, 16), st.integers(-3, 3))
triple_tie = st.builds(_tie, st.integers(-(2**39), 2**39), st.integers(1, 2**18 - 1).map(lambda d: 2 * d + 1),
                       st.integers(0, 16))
triple_any = st.builds(_near, quotients, st.integers(1, 2**35 - 1), st.integers(0, 16), st.integers(-(2**40), 2**40))


def _scaled_in_bounds(t):
    """Within round_scaled_div_f64's bounds: |num| < 2**62, 0 < den < 2**36, the quotient below 2**40."""
    num, den, shift = t
    return abs(num) < 2**62 and 0 < den < 2**36 and abs(Fraction(num * 2**shift, den)) < SCALED_F64_QUOTIENT


@given(st.lists(st.one_of(triple_near, triple_tie, triple_any).filter(_scaled_in_bounds), min_size=1, max_size=30),
       modes)
def test_float_estimated_scaled_division_is_the_exact_rounding(triples, mode):
    """round_scaled_div_f64 is the exact rounding of num 2**shift / den within its bounds, compiled and
    in plain Python: quotients up to 2**40, near-integers (where the estimate's floor may be one off)
    and exact ties."""
    from archsim.core.fixedpoint import ROUNDING_CODE

    code = ROUNDING_CODE[mode]
    nums, dens, shifts = (np.array(col, np.int64) for col in zip(*triples))
    out = np.zeros(len(triples), np.int64)
    _scaled_f64(nums, dens, shifts, code, out)
    want = [reference_round(Fraction(n * 2**s, d), mode) for n, d, s in triples]
    assert out.tolist() == want
    assert [int(round_scaled_div_f64(n, d, s, code)) for n, d, s in zip(nums, dens, shifts)] == want


def test_float_estimated_scaled_division_needs_its_corrections():
    """The estimate's floor lands on both sides of the true quotient for some of these, which the
    correction mends (a check that the test above reaches both corrections)."""
    rng = np.random.default_rng(3)
    triples = [_near(int(q), int(d), int(s), off) for q, d, s in zip(rng.integers(2**30, 2**40, 300),
                                                                      rng.integers(2**20, 2**35, 300),
                                                                      rng.integers(0, 17, 300))
               for off in (-1, 0, 1)]
    triples = [t for t in triples if _scaled_in_bounds(t)]
    est = [int(np.floor(np.float64(n) * (np.float64(2**s) / np.float64(d)))) - (n * 2**s) // d for n, d, s in triples]
    assert est.count(-1) > 5 and est.count(1) > 5
    nums, dens, shifts = (np.array(col, np.int64) for col in zip(*triples))
    for mode in Rounding:
        from archsim.core.fixedpoint import ROUNDING_CODE

        out = np.zeros(len(triples), np.int64)
        _scaled_f64(nums, dens, shifts, ROUNDING_CODE[mode], out)
        assert out.tolist() == [reference_round(Fraction(n * 2**s, d), mode) for n, d, s in triples]


def _decided_by_estimate(num, den, shift) -> bool:
    """Whether round_scaled_div_f64 decides from its float estimate alone (its fraction's margins)."""
    qf = np.float64(num) * (np.float64(2**shift) / np.float64(den))
    fr = qf - np.floor(qf)
    return bool(SCALED_F64_MARGIN <= fr <= 1 - SCALED_F64_MARGIN and abs(fr - 0.5) >= SCALED_F64_MARGIN)


def test_float_estimated_scaled_division_decides_most_quotients_by_the_estimate():
    """Quotients away from integers and halves take the estimate's floor and fraction (and the near
    ones, exact integers and ties among them, the remainder): both ways give the exact rounding,
    compiled and in plain Python, for every rounding, across the whole quotient range."""
    rng = np.random.default_rng(11)
    triples = [(int(n), int(d), int(s)) for n, d, s in zip(rng.integers(-(2**61), 2**61, 400),
                                                            rng.integers(1, 2**35, 400), rng.integers(0, 17, 400))]
    triples += [_near(int(q), int(d), int(s), off) for q, d, s in zip(rng.integers(-(2**40) + 2, 2**40 - 2, 100),
                                                                      rng.integers(1, 2**35, 100),
                                                                      rng.integers(0, 17, 100)) for off in (-1, 0, 1)]
    triples += [_tie(int(q), 2 * int(d) + 1, int(s)) for q, d, s in zip(rng.integers(-(2**30), 2**30, 50),
                                                                         rng.integers(1, 2**17, 50),
                                                                         rng.integers(0, 17, 50))]
    dens = rng.integers(1, 2**35, 200)  # quotients in (-2, 2): around truncate's and floor's difference at 0
    triples += [(int(rng.integers(-2 * d, 2 * d)), int(d), 0) for d in dens]
    triples = [t for t in triples if _scaled_in_bounds(t)]
    quick = [_decided_by_estimate(*t) for t in triples]
    assert sum(quick) > 100 and len(quick) - sum(quick) > 100  # both ways are taken
    nums, dens, shifts = (np.array(col, np.int64) for col in zip(*triples))
    for mode in Rounding:
        from archsim.core.fixedpoint import ROUNDING_CODE

        want = [reference_round(Fraction(n * 2**s, d), mode) for n, d, s in triples]
        out = np.zeros(len(triples), np.int64)
        _scaled_f64(nums, dens, shifts, ROUNDING_CODE[mode], out)
        assert out.tolist() == want
        assert [int(round_scaled_div_f64(n, d, s, ROUNDING_CODE[mode])) for n, d, s in triples] == want


@kernel
def _biased_shifts(nums, shift, code, out):
    add, neg, odd = shift_bias(shift, code)
    for i in range(nums.shape[0]):
        out[i] = round_shift_biased(nums[i], shift, add, neg, odd)


@given(st.lists(st.one_of(st.integers(-(2**50), 2**50), st.integers(-64, 64)), min_size=1, max_size=40),
       st.integers(0, 32), modes, st.booleans())
def test_biased_shift_is_the_rounding_of_the_shift(nums, shift, mode, ties):
    """round_shift_biased with shift_bias's bias is round_shift_code for every rounding: on ties
    (n = (2m + 1) 2**(shift - 1)), near them and anywhere, compiled and in plain Python."""
    from archsim.core.fixedpoint import ROUNDING_CODE

    if ties and shift > 0:
        ms = [n % 2**20 - 2**19 for n in nums]  # (2 m + 1) 2**(shift - 1) stays below 2**52
        nums = [(2 * m + 1) << (shift - 1) for m in ms] + [((2 * m + 1) << (shift - 1)) - 1 for m in ms]
    code = ROUNDING_CODE[mode]
    want = [reference_round(Fraction(n, 2**shift), mode) for n in nums]
    out = np.zeros(len(nums), np.int64)
    _biased_shifts(np.array(nums, np.int64), shift, code, out)
    assert out.tolist() == want
    add, neg, odd = shift_bias(shift, code)
    assert [int(round_shift_biased(np.int64(n), shift, add, neg, odd)) for n in nums] == want


@given(st.integers(-(2**60), 2**60), st.integers(0, 30), modes)
def test_round_shift_equals_round_div_by_the_power_of_two(num, shift, mode):
    from archsim.core.fixedpoint import ROUNDING_CODE, round_shift_code

    want = reference_round(Fraction(num, 2**shift), mode)
    assert round_shift_code(num, shift, ROUNDING_CODE[mode]) == want
    assert int(round_shift_code(np.array([num]), shift, ROUNDING_CODE[mode])[0]) == want


@kernel
def _fast_divisions(nums, dens, shifts, code, out, out_scaled):
    """round_div_fast and round_scaled_div_fast on (num, den, shift) triples, as the texture iterator
    and the derivatives' neighbours (area_engine.pixel_value) call them."""
    for i in range(nums.shape[0]):
        out[i] = round_div_fast(nums[i], dens[i], code)
        out_scaled[i] = round_scaled_div_fast(nums[i], dens[i], shifts[i], code)


def _across(q_bits, den, shift, off):
    """A numerator whose quotient num 2**shift / den lies near +-2**q_bits (one of the fast helpers'
    bounds, on either side), inside round_scaled_div_code's and floor_divmod_f64's other bounds."""
    sign = -1 if off % 2 else 1
    return _near(sign * (1 << q_bits), den, shift, off)


fast_triples = st.one_of(
    st.builds(_across, st.sampled_from([SCALED_F64_QUOTIENT_BITS, DIV_F64_QUOTIENT_BITS - 16, DIV_F64_QUOTIENT_BITS]),
              st.integers(1, 2**35 - 1), st.integers(0, 16), st.integers(-5, 5)),
    triple_near, triple_tie, triple_any,
    st.builds(_near, st.integers(-(2**46), 2**46), st.integers(1, 2**20), st.integers(0, 16), st.integers(-3, 3)),
    # large quotients, beyond both float estimates' reach
    st.tuples(st.integers(-(2**62) + 1, 2**62 - 1), st.integers(1, 2**12), st.integers(0, 16)))


def _scaled_exact_in_bounds(num, den, shift):
    """round_scaled_div_code's bound beyond the fast helpers' own: |num / den| 2**shift < 2**62."""
    return abs(Fraction(num * 2**shift, den)) < 2**62


@given(st.lists(fast_triples.filter(lambda t: abs(t[0]) < 2**62 and 0 < t[1] < 2**36), min_size=1, max_size=30),
       modes)
def test_the_fast_divisions_are_the_exact_roundings_on_both_sides_of_their_bounds(triples, mode):
    """round_div_fast is round_div and round_scaled_div_fast round_scaled_div (where that takes the
    triple), compiled and in plain Python, for quotients on both sides of the float estimates' bounds
    (2**50, 2**40) and far beyond, near-integers and ties."""
    from archsim.core.fixedpoint import ROUNDING_CODE

    code = ROUNDING_CODE[mode]
    nums, dens, shifts = (np.array(col, np.int64) for col in zip(*triples))
    out, out_scaled = np.zeros(len(triples), np.int64), np.zeros(len(triples), np.int64)
    _fast_divisions(nums, dens, shifts, code, out, out_scaled)
    want = [reference_round(Fraction(n, d), mode) for n, d, s in triples]
    assert out.tolist() == want
    assert [int(round_div_fast(n, d, code)) for n, d in zip(nums, dens)] == want
    scaled = [i for i, t in enumerate(triples) if _scaled_exact_in_bounds(*t)]
    want_scaled = [reference_round(Fraction(triples[i][0] * 2**triples[i][2], triples[i][1]), mode) for i in scaled]
    assert out_scaled[scaled].tolist() == want_scaled
    assert [int(round_scaled_div_fast(nums[i], dens[i], shifts[i], code)) for i in scaled] == want_scaled


def test_the_fast_divisions_are_exact_at_their_bounds():
    """Just inside each bound the float estimate is taken, at the bound the int64 division: the
    numerators den 2**50 (and den 2**(40 - shift)) and one less, either sign, in plain Python."""
    from archsim.core.fixedpoint import ROUNDING_CODE

    code = ROUNDING_CODE[Rounding.NEAREST_EVEN]
    for den in (1, 3, 2**35 - 1):
        for num in (den << DIV_F64_QUOTIENT_BITS, (den << DIV_F64_QUOTIENT_BITS) - 1, -(den << DIV_F64_QUOTIENT_BITS)):
            if abs(num) < 2**62:
                assert round_div_fast(num, den, code) == reference_round(Fraction(num, den), Rounding.NEAREST_EVEN)
        for shift in (0, 7, 16):
            bound = den << (SCALED_F64_QUOTIENT_BITS - shift)
            for num in (bound, bound - 1, -bound + 1):
                if abs(num) < 2**62:
                    want = reference_round(Fraction(num * 2**shift, den), Rounding.NEAREST_EVEN)
                    assert round_scaled_div_fast(num, den, shift, code) == want
