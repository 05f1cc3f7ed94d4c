"""Fixed-point formats as values, applied to int64 numpy arrays.

A FixedFormat names everything that decides a fixed-point number's bits: total bits, fraction bits,
signedness, the rounding used when a wider value is narrowed into it, and what happens on overflow
(wrap modulo 2**bits, as a plain adder does, or saturate at the format's limits). Raw values are
int64 arrays; a Fixed pairs raw values with their format, and arithmetic on two Fixed values of
different formats is an error rather than a silent cast (PyMTL3's width-checked Bits are the model).

Every conversion names its rounding. The rounding functions here are exact: integer quotients are
rounded from the exact remainder, and reals are converted through fractions.Fraction (or through
float64 only where the scaling by 2**frac is exact), so no result depends on the host's floating point.

Headroom: formats are limited to 62 bits, so the sum or difference of two raw values of one format
(|a|, |b| < 2**62) never wraps int64 before the format's own overflow rule is applied.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from fractions import Fraction

import numpy as np

from archsim.core.errors import FixedPointError
from archsim.core.jit import helper

MAX_BITS = 62  # see the module docstring: a + b of two 62-bit values fits int64


class Rounding(str, Enum):
    """How a value between two representable numbers is narrowed."""

    TRUNCATE = "truncate"  # toward zero (a C cast)
    FLOOR = "floor"  # toward minus infinity (dropping low bits of a two's-complement number)
    NEAREST_EVEN = "nearest-even"  # nearest, ties to even (IEEE default)
    NEAREST_AWAY = "nearest-away"  # nearest, ties away from zero (C round())
    NEAREST_UP = "nearest-up"  # nearest, ties toward plus infinity (add half, then floor)

    @property
    def symmetric(self) -> bool:
        """True when rounding commutes with negation: R(-x) == -R(x) for every x."""
        return self in (Rounding.TRUNCATE, Rounding.NEAREST_EVEN, Rounding.NEAREST_AWAY)

    @property
    def max_error(self) -> Fraction:
        """The largest |R(x) - x| in units of the last place (exclusive for directed roundings)."""
        return Fraction(1) if self in (Rounding.TRUNCATE, Rounding.FLOOR) else Fraction(1, 2)


class Overflow(str, Enum):
    """What a result outside the format's range becomes."""

    WRAP = "wrap"  # modulo 2**bits, as a plain adder drops its carry
    SATURATE = "saturate"  # clamped to the nearest limit


ROUNDING_CODE = {Rounding.TRUNCATE: 0, Rounding.FLOOR: 1, Rounding.NEAREST_EVEN: 2, Rounding.NEAREST_AWAY: 3,
                 Rounding.NEAREST_UP: 4}


@helper
def round_quotient_code(q, r, den, num, code):
    """The quotient num / den rounded by the rounding numbered `code` (ROUNDING_CODE), from its floor
    quotient q and remainder r (0 <= r < den). The one place where every rounding rule is decided.

    Operators only, so one body serves Python ints (any size), int64 numpy arrays and numba kernels.
    """
    twice = 2 * r
    above = twice > den
    tie = twice == den
    if code == 1:  # floor
        return q
    if code == 0:  # truncate
        return q + ((r != 0) & (num < 0))
    if code == 4:  # nearest-up
        return q + (above | tie)
    if code == 3:  # nearest-away
        return q + (above | (tie & (num > 0)))
    return q + (above | (tie & ((q & 1) == 1)))  # nearest-even


@helper
def round_div_code(num, den, code):
    """num / den rounded by rounding `code`, den > 0 (a scalar or an array). For int64 the caller
    guarantees |num| + den < 2**63: the remainder arithmetic never exceeds that."""
    q = num // den  # floor quotient
    return round_quotient_code(q, num - q * den, den, num, code)


@helper
def round_shift_code(num, shift, code):
    """num / 2**shift rounded by rounding `code`: the floor quotient by an arithmetic shift, no division
    (what an adder that drops low bits does; the span processors' iteration uses it)."""
    q = num >> shift
    return round_quotient_code(q, num - (q << shift), 1 << shift, num, code)


@helper
def floor_divmod_f64(num, den):
    """floor(num / den) and the remainder in [0, den), from a float64 estimate of the quotient
    corrected once, for int64 scalars in a kernel with |num| < 2**62, 0 < den < 2**53 and
    |num / den| < 2**50 (each caller proves its bound): an int64 division costs 40-90 cycles on this
    class of machine (Skylake-SP), and the Area Engine's edge walk took 40% more time so.

    Exactness: den converts exactly and num with relative error <= 2**-53, the division adds <= 2**-53,
    so the estimate is within 2**-52 (1 + 2**-54) |num / den| < 0.26 of the true quotient, its floor
    within 1 of the true floor, which one step each way mends; q den then stays within 2 den of num,
    below 2**63 (no wrap). No branch: numba inlines it."""
    q = np.int64(np.floor(np.float64(num) / np.float64(den)))
    r = num - q * den
    low = r < 0
    high = r >= den
    return q - low + high, r + den * low - den * high


@helper
def round_scaled_div_code(num, den, shift, code):
    """num * 2**shift / den rounded by rounding `code`, exactly, without forming num * 2**shift.

    num = q den + r (floor, 0 <= r < den) and r 2**shift = q2 den + r2 give the exact value F + r2/den
    with F = q 2**shift + q2 its floor. Every rounding decides from F's sign and parity and where r2
    lies in [0, den) (zero, below half, half, above half), so the decision is delegated to
    round_div_code on a small numerator with the same four facts: 4 s + cls over 4, where s is F's
    parity (0 or 1) when F >= 0, and parity - 2 (-2 or -1) when F < 0. Needs den 2**shift < 2**63 and
    |num / den| 2**shift < 2**62. Operators only (see round_div_code).
    """
    q = num // den
    r = num - q * den
    q2 = (r << shift) // den
    r2 = (r << shift) - q2 * den
    floor = (q << shift) + q2
    twice = 2 * r2
    cls = (r2 != 0) * 1 + (twice >= den) * 1 + (twice > den) * 1
    s = (floor & 1) - 2 * (floor < 0)
    return floor + (round_div_code(4 * s + cls, 4, code) - s)


SCALED_F64_QUOTIENT_BITS = 40
SCALED_F64_QUOTIENT = 2**SCALED_F64_QUOTIENT_BITS  # round_scaled_div_f64 takes quotients below this in magnitude
# round_scaled_div_f64 decides from its float estimate alone when the estimate's fraction lies this far
# from 0, 1/2 and 1 (its error is below 2**-11.4)
SCALED_F64_MARGIN = 2.0**-10


@helper
def round_scaled_div_f64(num, den, shift, code):
    """round_scaled_div_code(num, den, shift, code) for int64 scalars in a kernel whose quotient
    num 2**shift / den is below SCALED_F64_QUOTIENT = 2**40 in magnitude (each caller proves it: the
    Area Engine's start values at covered pixels, poly_engine HEADROOM), with |num| < 2**62,
    0 < den < 2**36 and shift <= 16: its floor quotient estimated in float64 and corrected once, in
    place of round_scaled_div_code's two int64 divisions (40-90 cycles each on this class of machine).

    Exactness: the estimate qf of Q = num 2**shift / den is num times 2**shift / den, each of the
    three (num's conversion, the ratio, the product) rounded with relative error <= 2**-53, so qf is
    within 3 2**-53 (1 + 2**-52) |Q| < 2**-11.4 of Q, and its floor q within 1 of floor(Q). (The ratio
    is the same for every parameter of a span: the compiler makes it once for the five start values,
    one division a span in place of five: 4% less time a fragment on the bench's small spans.)

    Most quotients are decided by qf alone: its fraction fr = qf - q is exact (Sterbenz) but for
    -1/2 < qf < 0, where qf + 1 rounds by at most 2**-53; so when fr lies in [M, 1 - M] and at least M
    from 1/2 (M = SCALED_F64_MARGIN = 2**-10, more than both errors together), Q has the floor q, is
    no integer, and lies on fr's side of the half (no tie): floor gives q, truncate q + 1 when q < 0
    (a negative non-integer), and every nearest rounding q + (fr > 1/2). The spans' start values on
    the bench and lit-mesh: about 5% less time a fragment. The others (integers, halves, values near
    them: an exact plane value on the grid is one) take the remainder, which is formed without
    num 2**shift: with qh = q >> shift and ql = q - qh 2**shift in [0, 2**shift),
    r = (num - qh den) 2**shift - ql den, where |num - qh den| <= 2 den < 2**37 (so qh den < 2**62 +
    2**37 and the shifted term < 2**53) and ql den < 2**52: nothing wraps. r lies in [-den, 2 den),
    which one step each way mends; the rounding then decides from (q, r) as round_div_code does (num
    carries the sign of num 2**shift)."""
    qf = np.float64(num) * (np.float64(1 << shift) / np.float64(den))
    fl = np.floor(qf)
    fr = qf - fl
    q = np.int64(fl)
    if fr >= SCALED_F64_MARGIN and fr <= 1.0 - SCALED_F64_MARGIN and abs(fr - 0.5) >= SCALED_F64_MARGIN:
        if code == 1:  # floor
            return q
        if code == 0:  # truncate
            return q + (q < 0)
        return q + (fr > 0.5)  # nearest, any tie rule: there is no tie
    qh = q >> shift
    r = ((num - qh * den) << shift) - (q - (qh << shift)) * den
    low = r < 0
    high = r >= den
    return round_quotient_code(q - low + high, r + den * low - den * high, den, num, code)


DIV_F64_QUOTIENT_BITS = 50  # floor_divmod_f64 takes quotients below 2**50 in magnitude


@helper
def round_div_fast(num, den, code):
    """round_div_code(num, den, code) for int64 scalars in a kernel with |num| < 2**62 and
    0 < den < 2**53, the quotient in any range: by floor_divmod_f64 where its bound holds,
    |num / den| < 2**50 (tested exactly, without a product: |num| >> 50 < den says |num| < den 2**50
    for an integer den), and by an int64 division (40-90 cycles on this class of machine) only where
    it does not. Both give the exact floor quotient and remainder, so the rounding is the same."""
    if (abs(num) >> DIV_F64_QUOTIENT_BITS) < den:
        q, r = floor_divmod_f64(num, den)
        return round_quotient_code(q, r, den, num, code)
    return round_div_code(num, den, code)


@helper
def round_scaled_div_fast(num, den, shift, code):
    """round_scaled_div_code(num, den, shift, code) for int64 scalars in a kernel with |num| < 2**62,
    0 < den < 2**36 and 0 <= shift <= 16, the quotient in any range round_scaled_div_code takes: by
    round_scaled_div_f64 where its bound holds, |num 2**shift / den| < 2**40 (tested exactly as
    |num| >> (40 - shift) < den, no product), and by round_scaled_div_code's two int64 divisions only
    where it does not (a pixel far outside its triangle)."""
    if (abs(num) >> (SCALED_F64_QUOTIENT_BITS - shift)) < den:
        return round_scaled_div_f64(num, den, shift, code)
    return round_scaled_div_code(num, den, shift, code)


@helper
def shift_bias(shift, code):
    """(add, neg, odd) with round_shift_code(n, shift, code) == round_shift_biased(n, shift, add, neg,
    odd) for every int64 n: the rounding as one biased shift, no branch per value (the span processors
    round five values a fragment). With half = 2**(shift - 1), floor (n >> shift) takes no bias;
    nearest-up adds half; nearest-away adds half, one less below zero (a negative tie stays at its
    floor, away from zero); truncate adds 2**shift - 1 below zero (any remainder lifts a negative
    quotient toward zero); nearest-even adds half - 1 and one more when the floor quotient is odd (a tie
    reaches the next integer only from an odd floor). No bias when shift is 0 (nothing is dropped)."""
    half = (1 << shift) >> 1
    if shift == 0 or code == 1:  # exact, or floor
        return 0, 0, 0
    if code == 0:  # truncate
        return 0, (1 << shift) - 1, 0
    if code == 4:  # nearest-up
        return half, 0, 0
    if code == 3:  # nearest-away
        return half, -1, 0
    return half - 1, 0, 1  # nearest-even


@helper
def round_shift_biased(n, shift, add, neg, odd):
    """n / 2**shift rounded with shift_bias's (add, neg, odd): (n + add + neg [n < 0] + odd (the floor
    quotient's low bit)) >> shift. Headroom: the bias is below 2**shift, so |n| < 2**62 - 2**shift fits."""
    return (n + add + neg * (n < 0) + odd * ((n >> shift) & 1)) >> shift


def round_div(num, den, rounding: Rounding):
    """num / den rounded to an integer as `rounding` says; exact for Python ints and int64 arrays."""
    if np.any(np.asarray(den) <= 0):
        raise ValueError("round_div needs a positive denominator")
    return round_div_code(num, den, ROUNDING_CODE[Rounding(rounding)])


def round_scaled_div(num, den, shift: int, rounding: Rounding):
    """num * 2**shift / den rounded as `rounding` says, exactly (see round_scaled_div_code)."""
    return round_scaled_div_code(num, den, shift, ROUNDING_CODE[Rounding(rounding)])


def round_fraction(x: Fraction, rounding: Rounding) -> int:
    """An exact rational rounded to an integer (a Python int, unbounded)."""
    return int(round_div(x.numerator, x.denominator, rounding))


def round_scaled_float(x: np.ndarray, frac: int, rounding: Rounding) -> np.ndarray:
    """float64 values times 2**frac rounded to int64, exactly.

    Scaling by a power of two is exact in binary floating point, and |x * 2**frac| < 2**53 keeps
    every step below exact (x - floor(x) is exact for such x), so the result is the correctly
    rounded integer. Values outside that range, NaN or infinities are an error.
    """
    s = np.ldexp(np.asarray(x, dtype=np.float64), frac)
    if not np.max(np.abs(s), initial=0.0) < 2.0**53:  # NaN propagates through max and fails the compare
        raise FixedPointError(f"value cannot be rounded exactly into a format with {frac} fraction bits")
    fl = np.floor(s)
    d = s - fl  # exact, 0 <= d < 1
    q = fl.astype(np.int64)
    if rounding is Rounding.FLOOR:
        return q
    if rounding is Rounding.TRUNCATE:
        return q + ((d != 0) & (s < 0))
    if rounding is Rounding.NEAREST_UP:
        return q + (d >= 0.5)
    if rounding is Rounding.NEAREST_AWAY:
        return q + ((d > 0.5) | ((d == 0.5) & (s > 0)))
    if rounding is Rounding.NEAREST_EVEN:
        return q + ((d > 0.5) | ((d == 0.5) & ((q & 1) == 1)))
    raise ValueError(f"unknown rounding {rounding!r}")


@helper
def fit_code(raw, lo, hi, bits, saturate):
    """raw brought into [lo, hi]: clamped (saturate) or wrapped modulo 2**bits (two's complement).

    Operators only, so one body serves Python ints, int64 arrays and numba kernels (% is a floor
    modulo in all three).
    """
    if saturate:
        return raw + (lo - raw) * (raw < lo) + (hi - raw) * (raw > hi)
    return (raw - lo) % (1 << bits) + lo


@dataclass(frozen=True)
class FixedFormat:
    """A fixed-point number format: raw integer r stands for r / 2**frac."""

    bits: int
    frac: int
    signed: bool
    rounding: Rounding = Rounding.NEAREST_EVEN
    overflow: Overflow = Overflow.WRAP

    def __post_init__(self):
        if not 1 <= self.bits <= MAX_BITS:
            raise FixedPointError(f"a fixed-point format has 1..{MAX_BITS} bits, not {self.bits}")
        if self.frac < 0:
            raise FixedPointError(f"fraction bits must be >= 0, not {self.frac}")
        object.__setattr__(self, "rounding", Rounding(self.rounding))
        object.__setattr__(self, "overflow", Overflow(self.overflow))

    def __str__(self) -> str:
        sign = "s" if self.signed else "u"
        return f"{sign}{self.bits}.{self.frac} ({self.rounding.value}, {self.overflow.value})"

    @property
    def lo(self) -> int:
        """The smallest raw value."""
        return -(1 << (self.bits - 1)) if self.signed else 0

    @property
    def hi(self) -> int:
        """The largest raw value."""
        return (1 << (self.bits - 1)) - 1 if self.signed else (1 << self.bits) - 1

    def overflows(self, raw) -> np.ndarray:
        """Which raw values lie outside the format's range."""
        raw = np.asarray(raw)
        return (raw < self.lo) | (raw > self.hi)

    def fit(self, raw) -> np.ndarray:
        """Bring raw values into range by the format's overflow rule (wrap or saturate)."""
        return fit_code(np.asarray(raw, dtype=np.int64), self.lo, self.hi, self.bits,
                        self.overflow is Overflow.SATURATE)

    def fit_int(self, raw: int) -> int:
        """fit() for one Python int of any size (used on exact scalar conversions)."""
        return fit_code(raw, self.lo, self.hi, self.bits, self.overflow is Overflow.SATURATE)

    def from_real(self, x: float | Fraction, rounding: Rounding | None = None) -> int:
        """One real number to a raw value: exact rational rounding, then the overflow rule."""
        r = self.rounding if rounding is None else Rounding(rounding)
        return self.fit_int(round_fraction(Fraction(x) * (1 << self.frac), r))

    def from_float(self, x, rounding: Rounding | None = None) -> Fixed:
        """float64 array to Fixed: exact rounding (see round_scaled_float), then the overflow rule."""
        r = self.rounding if rounding is None else Rounding(rounding)
        return Fixed(self, self.fit(round_scaled_float(x, self.frac, r)))

    def to_float(self, raw) -> np.ndarray:
        """Raw values to float64 (exact while |raw| < 2**53)."""
        return np.ldexp(np.asarray(raw, dtype=np.float64), -self.frac)


class Fixed:
    """Raw int64 values tagged with their FixedFormat; + and - only between equal formats."""

    __slots__ = ("fmt", "raw")

    def __init__(self, fmt: FixedFormat, raw):
        self.fmt = fmt
        self.raw = np.asarray(raw, dtype=np.int64)

    def _same(self, other: Fixed, op: str) -> None:
        if not isinstance(other, Fixed):
            raise FixedPointError(f"cannot {op} a {self.fmt} value and a plain {type(other).__name__}")
        if other.fmt != self.fmt:
            raise FixedPointError(f"cannot {op} values of different formats: {self.fmt} and {other.fmt}")

    def __add__(self, other: Fixed) -> Fixed:
        self._same(other, "add")
        return Fixed(self.fmt, self.fmt.fit(self.raw + other.raw))

    def __sub__(self, other: Fixed) -> Fixed:
        self._same(other, "subtract")
        return Fixed(self.fmt, self.fmt.fit(self.raw - other.raw))

    def __neg__(self) -> Fixed:
        return Fixed(self.fmt, self.fmt.fit(-self.raw))

    def __eq__(self, other) -> bool:
        return isinstance(other, Fixed) and other.fmt == self.fmt and np.array_equal(self.raw, other.raw)

    __hash__ = None

    def to(self, fmt: FixedFormat, rounding: Rounding) -> Fixed:
        """Convert to another format, naming the rounding used when fraction bits are dropped."""
        shift = fmt.frac - self.fmt.frac
        if shift >= 0:
            # Headroom: shifting left cannot lose bits while the result stays in int64.
            if self.raw.size and int(np.max(np.abs(self.raw))) >= (1 << (62 - shift)):
                raise FixedPointError(f"converting {self.fmt} to {fmt} would overflow int64")
            raw = self.raw << shift
        else:
            raw = round_div(self.raw, 1 << -shift, Rounding(rounding))
        return Fixed(fmt, fmt.fit(raw))

    def to_float(self) -> np.ndarray:
        return self.fmt.to_float(self.raw)

    def __repr__(self) -> str:
        return f"Fixed({self.fmt}, {self.raw!r})"
