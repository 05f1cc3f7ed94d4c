"""Sub-pixel sample patterns: where in (or around) the pixel each pass of an accumulation samples.

A pattern is an (n, 2) float64 array of offsets in pixels, x then y, from the pixel's centre: the
pixel is [-0.5, 0.5)^2 (multisample's offsets, the negated positions of a subpixel grid that starts
at the pixel's lower left corner, lie in (-0.5, 0.5]^2). A pass rendered with subpixmap(..., dx, dy) (appendix A) moves the image by
(dx, dy) pixels, so each pixel samples the scene at offset -(dx, dy) from its centre; the filters are
symmetric, so a pattern and its negation serve alike (filters.convolution_kernel says which sign it
takes). Every pattern lies in the pixel except gaussian(), whose samples spread over its
radius (the Gaussian's support, 3 x 3 pixels by default: section 3.4 samples "the region surrounding
each pixel center"). Random patterns draw from numpy's default Generator seeded with `seed`, so a
seed gives the same pattern on every run of one numpy build.

- regular(nx, ny): section 3.3's n x m grid, cell centres. regular(n) for any n: the centres of
  strata(n) (below), which is the square grid when n is a square.
- relaxation(n, seed): Figure 4's patterns, points pushed apart by mutual repulsion (section 3.3).
- jittered(nx, ny, seed): one uniform point in each cell of the grid (stratified sampling).
  jittered(n, seed) for any n: one uniform point in each of strata(n)'s n cells.
- uniform_random(n, seed): n independent uniform points.
- gaussian(n, seed, sigma): Gaussian-distributed offsets for importance sampling (section 3.4's
  second way), truncated to the radius.
- multisample(n): the multisample framebuffer's built-in sample positions (raster.sample_positions
  = ""), so that n accumulated passes sample where n-sample multisample does; multisample(n,
  interleave=m): the same scaled to interleave with an m-sample framebuffer's positions, for m
  samples in each of n passes (effective_positions() gives the m x n points).

strata(n): n equal-area cells for any n. ny = the integer nearest sqrt(n) rows, bottom to top; row r
holds k_r = floor((r + 1) n / ny) - floor(r n / ny) cells (the n cells spread evenly over the rows),
is k_r / n high and is split into k_r equal widths, so every cell has area 1/n and is nearly square
(longer side at most twice the shorter for every n but 3, where it is 3; at most 1.67 from n = 9).
When n = ny * nx (12 = 3 x 4, 16 = 4 x 4, 20 = 4 x 5) these are the grid's cells. This was
preferred to the nearest grid with n of its cells (it leaves empty strata, holes the size of a
cell) and to a 1-D Latin hypercube (stratified in x and y separately, but not in 2-D: n-rooks
patterns can clump along a diagonal).

Metrics: min_distance() (on the torus, as the patterns tile) and discrepancy() (star discrepancy,
exact). make(name, n, seed, **options) builds any pattern of PATTERNS by name; save()/load() keep
one as .npz, plot() draws it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from archsim.generators import GeneratorError, call_with_options, check_int, check_points, check_positive, lookup
from archsim.generators.filters import RADIUS, SIGMA
from archsim.core.outputs import atomic_write

# The relaxation's step schedule (see relaxation()), tuned on the Figure 4 counts, 8 seeds each: with
# these every count and seed reaches a minimum distance of at least 0.88 of hexagonal_spacing, except
# n = 3 (0.76 from every start: a minimum of the soft-disc energy, though 0.81 exists), and twice the
# iterations gains at most 3% (n = 66) at twice the time.
ITERATIONS = 400
STEP_START = 2.0  # over-relaxed: a lone overlapping pair would be pushed apart twice over
STEP_END = 0.1  # the last step, reached geometrically: a tenth of what separates a lone pair
STEP_CAP = 0.5  # no point moves more than this fraction of the repulsion radius in one step


def wrap(x):
    """x on the unit torus: the representative in [-0.5, 0.5)."""
    y = np.asarray(x, dtype=np.float64)
    y = y - np.floor(y + 0.5)
    # floor(y + 0.5) is computed from a rounded sum, which can leave y at -0.5 - ulp or at 0.5.
    return np.where(y >= 0.5, y - 1.0, np.where(y < -0.5, y + 1.0, y))


def hexagonal_spacing(n: int) -> float:
    """The nearest-neighbour distance of n points in a hexagonal lattice of unit area, sqrt(2 / (sqrt(3) n)).

    An upper bound on the minimum distance d of any n points on the unit torus: discs of diameter d
    about them pack it, and no packing of the plane is denser than the hexagonal one, pi / sqrt(12)
    (Fejes Toth), so n pi d**2 / 4 <= pi / sqrt(12). min_distance / hexagonal_spacing is therefore a
    quality in (0, 1].
    """
    return math.sqrt(2.0 / (math.sqrt(3.0) * n))


# ---------------------------------------------------------------------------------------------
# Strata, regular and jittered


def rows(n: int) -> list[int]:
    """Cells per row, bottom to top, of strata(n) (see the module docstring)."""
    n = check_int("n", n, 1)
    ny = math.isqrt(n)
    if n - ny * ny > ny:  # sqrt(n) >= ny + 1/2 exactly when n > ny**2 + ny
        ny += 1
    return [(r + 1) * n // ny - r * n // ny for r in range(ny)]


def _counts(shape: tuple, fname: str) -> list[int]:
    """Cells per row for a call fname(nx, ny) or fname(n)."""
    if len(shape) == 1:
        return rows(shape[0])
    if len(shape) == 2:
        nx, ny = check_int("nx", shape[0], 1), check_int("ny", shape[1], 1)
        return [nx] * ny
    raise GeneratorError(f"{fname} takes (nx, ny) or (n), got {len(shape)} sizes")


def _cells(counts: list[int]):
    """Per cell, bottom row first and left to right in a row: (column, cells in its row, cells
    below its row, cells up to the top of its row), and the total. Integers, so that every boundary
    and centre below is one exactly rounded ratio and mirror-image cells get mirror-image values."""
    col, k, lo, hi = [], [], [], []
    below = 0
    for count in counts:
        col += range(count)
        k += [count] * count
        lo += [below] * count
        hi += [below + count] * count
        below += count
    return (np.array(col), np.array(k), np.array(lo), np.array(hi)), below


def strata(*shape: int) -> np.ndarray:
    """The cells of strata(nx, ny) (the grid) or strata(n), as an (n, 4) array [x0, y0, x1, y1].

    A cell is [x0, x1) x [y0, y1); the cells tile [-0.5, 0.5)^2, each of area 1/n.
    """
    (c, k, lo, hi), n = _cells(_counts(shape, "strata"))
    return np.stack([(2 * c - k) / (2 * k), (2 * lo - n) / (2 * n),
                     (2 * c + 2 - k) / (2 * k), (2 * hi - n) / (2 * n)], axis=1)


def regular(*shape: int) -> np.ndarray:
    """regular(nx, ny): the centres of an nx x ny grid of cells (section 3.3); regular(n): strata(n)'s centres.

    Rows bottom to top, left to right within a row: point r * nx + c of the grid is at
    ((2c + 1 - nx) / (2 nx), (2r + 1 - ny) / (2 ny)), exactly symmetric about the centre.
    """
    (c, k, lo, hi), n = _cells(_counts(shape, "regular"))
    return np.stack([(2 * c + 1 - k) / (2 * k), (lo + hi - n) / (2 * n)], axis=1)


def jittered(*args: int) -> np.ndarray:
    """jittered(nx, ny, seed) or jittered(n, seed): one uniform point in each cell of strata(...).

    Points in the order of the cells (rows bottom to top, left to right).
    """
    if len(args) not in (2, 3):
        raise GeneratorError(f"jittered takes (nx, ny, seed) or (n, seed), got {len(args)} arguments")
    *shape, seed = args
    box = strata(*shape)
    u = _rng(seed).random(box[:, :2].shape)
    p = box[:, :2] + u * (box[:, 2:] - box[:, :2])
    return np.minimum(p, np.nextafter(box[:, 2:], -np.inf))  # the product may round up onto x1


# ---------------------------------------------------------------------------------------------
# Random and relaxed


def _rng(seed) -> np.random.Generator:
    return np.random.default_rng(check_int("seed", seed, 0))


def uniform_random(n: int, seed: int) -> np.ndarray:
    """n independent points uniform on the pixel."""
    return _rng(seed).random((check_int("n", n, 1), 2)) - 0.5  # [0, 1) - 0.5 is exact: [-0.5, 0.5)


def relaxation(n: int, seed: int, iterations: int = ITERATIONS) -> np.ndarray:
    """Figure 4's patterns: n random points pushed apart by mutual repulsion until evenly spread.

    The paper says only that points start randomly distributed in the pixel and are moved
    incrementally in response to repulsion forces. Here:

    Force law: a soft disc. Two points closer than R = hexagonal_spacing(n) (the spacing they would
    have in the densest packing) push each other apart along their line with force 1 - r / R, which
    falls linearly to 0 at r = R; farther points do not interact. Distances are on the torus (the
    nearest image of each point, plus the neighbouring pixels' images when R > 1/2, i.e. n <= 4), so
    the pattern tiles across pixels without a seam. A force of finite range is exact on the torus
    with no lattice sum to truncate; long-range laws (1/r**2, 1/r**4) measured no better (and
    1/r**2 worse) minimum distances on the Figure 4 counts.

    Steps: on step t of T every point moves by eta_t * (R / 2) * (its total force), at most
    STEP_CAP * R (a near-coincident random start cannot throw a point across the pixel), with eta_t
    falling geometrically from STEP_START to STEP_END. At eta = 1 a lone overlapping pair would be
    separated in one step; starting above that shakes the points out of poor arrangements, and the
    decay lets them settle.

    The result is translated on the torus so that its mean is the pixel centre, exactly: the box
    filter over it then shifts the image by no fraction of a pixel, and n = 1 gives the centre.
    Few points often reach the same optimum from different seeds: n = 2 always ends as a diagonal
    pair, (1/4, -1/4) and (-1/4, 1/4) or its mirror image.
    """
    n = check_int("n", n, 1)
    iterations = check_int("iterations", iterations, 0)
    rng = _rng(seed)
    if n == 1:
        return np.zeros((1, 2))
    p = rng.random((n, 2)) - 0.5
    radius = hexagonal_spacing(n)
    shifts = (-1.0, 0.0, 1.0) if radius > 0.5 else (0.0,)
    images = np.array([(sx, sy) for sx in shifts for sy in shifts])
    for t in range(iterations):
        eta = STEP_START * (STEP_END / STEP_START) ** (t / max(iterations - 1, 1))
        d = wrap(p[:, None, :] - p[None, :, :])[:, :, None, :] + images  # (i, j, image, xy): i - j
        r = np.hypot(d[..., 0], d[..., 1])
        push = np.where(r > 0, np.clip(1.0 - r / radius, 0.0, None) / np.where(r > 0, r, 1.0), 0.0)
        step = eta * 0.5 * radius * (d * push[..., None]).sum(axis=(1, 2))
        length = np.hypot(step[:, 0], step[:, 1])
        cap = STEP_CAP * radius
        step *= np.where(length > cap, cap / np.where(length > 0, length, 1.0), 1.0)[:, None]
        p = wrap(p + step)
    return _centre_on_torus(p)


def _centre_on_torus(p: np.ndarray) -> np.ndarray:
    """p translated on the torus, the least distance, so that its mean is exactly 0 on each axis.

    Per axis, the mean of wrap(x + t) rises with slope 1 in t and drops by 1/n each time a point
    wraps; it averages 0 over a period and only drops, so it passes through 0 on a rising stretch,
    where t = K / n - mean(x) for the net K points that wrapped. Try every K in one period of t and
    keep the least |t| among those that do centre the points.
    """
    n = len(p)
    out = np.empty_like(p)
    for axis in range(2):
        x = p[:, axis]
        shifts = [t for t in (k / n - x.mean() for k in range(-n, n + 1)) if abs(t) <= 0.5]
        offcentre = [abs(wrap(x + t).mean()) for t in shifts]
        centred = [t for t, m in zip(shifts, offcentre) if m < 1e-12]  # 0 up to rounding
        t = min(centred, key=abs) if centred else shifts[int(np.argmin(offcentre))]
        out[:, axis] = wrap(x + t)
    return out


# ---------------------------------------------------------------------------------------------
# Gaussian


def gaussian(n: int, seed: int, sigma: float = SIGMA, radius: float = RADIUS, base: str = "random") -> np.ndarray:
    """n offsets distributed as the Gaussian of standard deviation sigma pixels, truncated to the
    square [-radius, radius)^2 (section 3.4's second way, importance sampling).

    Truncated, not wrapped: resampling the tails inside the support gives exactly the Gaussian the
    first and third ways use (filters.gauss, cut at the same radius), whereas wrapping the tails
    back in would add weight far from the centre. The defaults, sigma 0.5 and radius 1.5, are
    filters.SIGMA and filters.RADIUS.

    The offsets are a `base` pattern of the pixel (a PATTERNS name, default "random") pushed through
    the truncated Gaussian's inverse distribution function on each axis: from independent uniform
    points that is exact sampling of independent Gaussian points; from "jittered" or "relaxation"
    it keeps their even spread in the Gaussian's measure (fewer samples for the same noise).
    """
    n = check_int("n", n, 1)
    sigma = check_positive("sigma", sigma)
    radius = check_positive("radius", radius)
    if base in ("gaussian", "multisample") or base not in PATTERNS:  # (multisample: a fixed table, few counts)
        raise GeneratorError(f"base must be one of "
                             f"{', '.join(b for b in sorted(PATTERNS) if b not in ('gaussian', 'multisample'))}, "
                             f"got {base!r}")
    u = PATTERNS[base](n, seed) + 0.5  # the base pattern's cumulative probabilities, in [0, 1)
    return _truncated_gaussian_quantile(u, sigma, radius)


_erfc = np.vectorize(math.erfc, otypes=[np.float64])


def _truncated_gaussian_quantile(q: np.ndarray, sigma: float, radius: float) -> np.ndarray:
    """The x in [-radius, radius) with F(x) = q, F the distribution function of N(0, sigma**2) truncated
    to [-radius, radius). By bisection (64 halvings reach a float64 ulp), with the normal
    distribution function from erfc, which keeps the lower tail's precision."""
    def cdf(x):
        return 0.5 * _erfc(-x / (sigma * math.sqrt(2.0)))

    c_lo, c_hi = cdf(np.float64(-radius)), cdf(np.float64(radius))
    lo = np.full(q.shape, -radius)
    hi = np.full(q.shape, radius)
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        below = (cdf(mid) - c_lo) / (c_hi - c_lo) < q
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return lo  # F(lo) < q <= F(hi), or lo = -radius when q = 0: always inside [-radius, radius)


# ---------------------------------------------------------------------------------------------
# The registry


def _regular(n: int, seed: int, *, nx: int | None = None, ny: int | None = None) -> np.ndarray:
    check_int("seed", seed, 0)  # checked like every pattern's, though the grid has no randomness
    return regular(*_shape(n, nx, ny))


def _jittered(n: int, seed: int, *, nx: int | None = None, ny: int | None = None) -> np.ndarray:
    return jittered(*_shape(n, nx, ny), seed)


def _shape(n: int, nx, ny) -> tuple[int, ...]:
    """(nx, ny) when make() was given both (they must multiply to n), else (n,)."""
    if nx is None and ny is None:
        return (n,)
    if nx is None or ny is None:
        raise GeneratorError("give both nx and ny, or neither")
    if check_int("nx", nx, 1) * check_int("ny", ny, 1) != n:
        raise GeneratorError(f"nx * ny = {nx * ny} is not n = {n}")
    return (nx, ny)


def multisample(n: int, seed: int, *, interleave: int | None = None) -> np.ndarray:
    """The multisample framebuffer's built-in sample positions for n samples (DEFAULT_SAMPLE_POSITIONS of
    archsim/core/config.py, (x, y) subpixels of the 8x8 grid from the pixel's lower left corner) as
    pass offsets: p_i = (1/2 - x_i / 8, 1/2 - y_i / 8), so that pass i, whose pixels sample the scene at
    -p_i from their centres, samples where multisample sample i does. n passes of this pattern on a
    point-sampled machine and n samples per pixel on a multisample one (raster.samples = n with the
    built-in table) see the same points (tests/units/test_multisample.py shows they agree exactly on a
    flat scene). n = 1 is the pixel centre; other counts without a table are errors. The seed is
    unused (the table is fixed).

    interleave = m: the passes of a machine whose framebuffer holds m samples of the built-in table
    (both methods at once: m samples in each of n passes). Pass i moves all m samples by -p_i, so the
    table itself as pass offsets would put the effective positions s_j - p_i on sums of pairs of the
    same table (at 4 x 4 only 9 distinct points: 4 of the 16 at the centre, 12 on or beyond the
    pixel's edge). Instead the n-table is scaled by 1/c about the centre, c the number of distinct x
    positions of the m-table (m for the n-rooks tables of 2, 4 and 8, 4 for the 4x4 grid of 16): each sample's n positions then lie in
    its own 1/c-pixel cell, the m x n effective positions are distinct, and for 4 x 4 they are a
    16-rooks pattern on the 32x32 grid (16 distinct x and 16 distinct y: a near-vertical edge sees
    16 levels), inside the pixel and centred on it; 1/c is the largest scale that keeps them in the
    pixel (1/3 at 4 x 4 reaches its edge). The offsets are multiples of 1/(8c) pixel, finer than an
    8x8 vertex grid (geometry.subpixel_bits = 3): there each vertex snaps to the grid after the
    offset moves it, so a pass moves a vertex by a whole subpixel or not at all, and the positions
    are distinct relative to the exact scene on average over the vertices (the offsets dither the
    snap), not in every triangle (tests/generators/test_patterns.py checks the positions)."""
    from archsim.core.config import DEFAULT_SAMPLE_POSITIONS

    n = check_int("n", n, 1)
    check_int("seed", seed, 0)
    if interleave is not None and check_int("interleave", interleave, 2) not in DEFAULT_SAMPLE_POSITIONS:
        raise GeneratorError(f"interleave: the multisample tables are for {', '.join(map(str, DEFAULT_SAMPLE_POSITIONS))} "
                             f"samples, not {interleave}")
    if n == 1:
        return np.zeros((1, 2))
    if n not in DEFAULT_SAMPLE_POSITIONS:
        raise GeneratorError(f"pattern 'multisample' has tables for {', '.join(map(str, DEFAULT_SAMPLE_POSITIONS))} "
                             f"samples (and 1, the centre), not {n}")
    p = np.array([(0.5 - x / 8, 0.5 - y / 8) for x, y in DEFAULT_SAMPLE_POSITIONS[n]], np.float64)
    if interleave is None:
        return p
    return p / len({x for x, _ in DEFAULT_SAMPLE_POSITIONS[interleave]})


def effective_positions(samples: np.ndarray, passes: np.ndarray) -> np.ndarray:
    """Where m samples per pixel in each of n passes sample, as (n * m, 2) offsets from the pixel centre
    (pass by pass): pass i's offset p_i moves the image by +p_i, so sample j at s_j samples s_j - p_i."""
    samples, passes = np.asarray(samples, np.float64), np.asarray(passes, np.float64)
    return (samples[None, :, :] - passes[:, None, :]).reshape(-1, 2)


def framebuffer_offsets(m: int) -> np.ndarray:
    """The m-sample built-in table's positions as offsets from the pixel centre ((0, 0) for m = 1)."""
    return -multisample(m, 0)


# Every entry is called as f(n, seed, **options); make() checks the options against its signature.
PATTERNS = {
    "regular": _regular,
    "relaxation": relaxation,
    "jittered": _jittered,
    "random": uniform_random,
    "gaussian": gaussian,
    "multisample": multisample,
}


def make(name: str, n: int, seed: int = 0, **options) -> np.ndarray:
    """The pattern PATTERNS[name] of n points; unknown names and options are errors that name them.

    Options: regular and jittered take nx, ny (both, with nx * ny = n; without them strata(n)),
    relaxation takes iterations, gaussian takes sigma, radius and base. regular checks the seed but
    has no use for it.
    """
    return call_with_options("pattern", name, lookup(PATTERNS, "pattern", name), (n, seed), options)


def in_own_order(points: np.ndarray, seed: int, stream: int) -> np.ndarray:
    """The points (or values) in an order of their own: a permutation from default_rng([seed, stream]).

    jittered and regular points come in cell order (rows bottom to top), so two patterns paired pass by
    pass (a lens point and a sub-pixel offset, or a point and a time) are correlated through that order
    even when drawn from different seeds: each put in its own order, with its own stream, they are not."""
    return points[np.random.default_rng([seed, stream]).permutation(len(points))]


# ---------------------------------------------------------------------------------------------
# Metrics


def min_distance(points, torus: bool = True, width: float = 1.0) -> float:
    """The least distance between two points, in pixels.

    torus: distances wrap around the square [-width/2, width/2)^2 (the pixel by default), as they do
    between the samples of neighbouring pixels when the pattern tiles the image. A single point is
    then at distance `width` from its own image in the next pixel; without the torus it has no
    neighbour and the distance is infinite.
    """
    p = check_points(points)
    width = check_positive("width", width)
    if len(p) == 1:
        return width if torus else math.inf
    d = p[:, None, :] - p[None, :, :]
    if torus:
        d = wrap(d / width) * width
    r = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(r, np.inf)
    return float(r.min())


def discrepancy(points, width: float = 1.0) -> float:
    """The star discrepancy of the points in the square [-width/2, width/2)^2, exactly.

    With the points mapped to u in [0, 1)^2, D* = sup over boxes B = [0, a) x [0, b) of
    |#{u in B} / n - a b|. The supremum is reached at box corners on the grid of the points'
    coordinates (and 1): with X the points' x coordinates and 1, Y likewise,

        D* = max over a in X, b in Y of max(#{u <= (a, b)} / n - a b, a b - #{u < (a, b)} / n),

    counting closed boxes for the excess (a corner just past a point takes it in) and open ones
    for the shortfall (a corner just short of one leaves it out); see Doerr, Gnewuch and Wahlstrom,
    "Calculation of discrepancy measures and applications", A Panorama of Discrepancy Theory
    (Springer LNM 2107, 2014). Both counts come
    from a 2-D cumulative sum of the points on that grid: O(n**2) time and memory.
    """
    p = check_points(points)
    width = check_positive("width", width)
    u = p / width + 0.5
    if np.any(u < 0) or np.any(u >= 1):
        raise GeneratorError(f"discrepancy: points must lie in [-{width / 2}, {width / 2})^2")
    n = len(u)
    xs = np.unique(np.append(u[:, 0], 1.0))
    ys = np.unique(np.append(u[:, 1], 1.0))
    hist = np.zeros((len(xs), len(ys)))
    np.add.at(hist, (np.searchsorted(xs, u[:, 0]), np.searchsorted(ys, u[:, 1])), 1)
    closed = hist.cumsum(axis=0).cumsum(axis=1)  # closed[a, b] = #{u <= (xs[a], ys[b])}
    open_ = np.zeros_like(closed)  # open_[a, b] = #{u < (xs[a], ys[b])} = closed[a - 1, b - 1]
    open_[1:, 1:] = closed[:-1, :-1]
    area = xs[:, None] * ys[None, :]
    return float(max((closed / n - area).max(), (area - open_ / n).max()))


# ---------------------------------------------------------------------------------------------
# Files


def save(points, path) -> None:
    """The pattern as an .npz holding one float64 (n, 2) array named "points"."""
    p = check_points(points)
    atomic_write(Path(path), lambda f: np.savez(f, points=p))


def load(path) -> np.ndarray:
    """A pattern written by save(), read with allow_pickle=False."""
    with np.load(Path(path), allow_pickle=False) as z:
        if set(z.files) != {"points"}:
            raise GeneratorError(f"{path}: a pattern file holds one array named 'points', found {sorted(z.files)}")
        p = z["points"]
    if p.dtype != np.float64:
        raise GeneratorError(f"{path}: points must be float64, found {p.dtype}")
    return check_points(p, f"{path}: points")


def plot(points, path, name: str = "pattern", width: float | None = None) -> None:
    """A PNG of the pattern: the pixel's square, the points, and a title with the name, n, the
    minimum distance and the discrepancy.

    width: the square the metrics are taken over, default the smallest odd number of pixels that
    holds the points (1, the pixel, for all but gaussian patterns; there the neighbouring pixels are
    drawn too). The minimum distance is on the torus when that square is the pixel.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # Agg directly: no pyplot state
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    p = check_points(points)
    if width is None:
        width = 1
        while np.any(np.abs(p) > width / 2) or np.any(p >= width / 2):
            width += 2
    fig = Figure(figsize=(4.5, 4.8), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    half = width / 2
    for edge in np.arange(-half, half + 0.5, 1.0)[1:-1]:  # the neighbouring pixels' boundaries
        ax.axvline(edge, color="0.8", lw=0.8)
        ax.axhline(edge, color="0.8", lw=0.8)
    ax.add_patch(Rectangle((-0.5, -0.5), 1.0, 1.0, fill=False, lw=1.5, color="black"))
    ax.plot(p[:, 0], p[:, 1], "o", ms=max(2.0, 6.0 - len(p) / 20), color="tab:red")
    ax.set_xlim(-half - 0.05, half + 0.05)
    ax.set_ylim(-half - 0.05, half + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x offset (pixels)")
    ax.set_ylabel("y offset (pixels)")
    d = min_distance(p, torus=width == 1, width=width)
    over = "" if width == 1 else f" over {width} x {width} pixels"
    ax.set_title(f"{name}, n = {len(p)}\nmin distance {d:.4f}, discrepancy{over} {discrepancy(p, width):.4f}",
                 fontsize=10)
    fig.tight_layout()
    atomic_write(Path(path), lambda f: fig.savefig(f, format="png"))
