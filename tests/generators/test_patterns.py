"""Sample patterns: shape, range, determinism, strata, relaxation against random, the metrics, files."""

import functools
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from archsim.core.errors import ArchsimError
from archsim.generators import GeneratorError
from archsim.generators import patterns as P
from archsim.generators.filters import RADIUS

FIGURE_4 = (1, 2, 3, 4, 5, 8, 16, 23, 33, 60, 66)  # Figure 4's counts, 23 (Figures 3, 7-10), 66 (Figure 11)
RANDOM = ("relaxation", "jittered", "random", "gaussian")  # the patterns that depend on the seed


@functools.lru_cache(maxsize=None)
def relaxed(n: int, seed: int = 0) -> np.ndarray:
    p = P.relaxation(n, seed)
    p.flags.writeable = False  # shared between tests
    return p


def median_random(metric, n: int, seed: int, count: int = 5) -> float:
    return float(np.median([metric(P.uniform_random(n, seed + 1 + k)) for k in range(count)]))


def inside(p: np.ndarray, half: float = 0.5) -> bool:
    return bool(np.all(p >= -half) and np.all(p < half))


# ------------------------------------------------------------------------------------------ every pattern


@settings(max_examples=60)
@given(st.sampled_from(sorted(P.PATTERNS)), st.integers(1, 40), st.integers(0, 2**32))
def test_every_pattern_has_its_shape_range_and_seed(name, n, seed):
    if name == "multisample":  # a table per sample count (multisample's own test below)
        n = (1, 2, 4, 8, 16)[n % 5]
    p = P.make(name, n, seed)
    assert p.shape == (n, 2) and p.dtype == np.float64
    if name == "multisample":  # sampling at -p, on the subpixel grid from the pixel's corner: p in (-1/2, 1/2]
        assert inside(-p)
    else:
        assert inside(p, RADIUS if name == "gaussian" else 0.5)
    assert np.array_equal(p, P.make(name, n, seed))  # deterministic
    # Relaxations of few points reach the same optimum from many starts (n = 2: one of two diagonals).
    if name in RANDOM and not (name == "relaxation" and n <= 5):
        assert not np.array_equal(p, P.make(name, n, seed + 1))


def test_wrap_keeps_the_torus_half_open():
    x = np.array([0.5, -0.5, 1.5, -1.5, 0.49999999999999994, -0.5000000000000001, 0.5 - 2**-54, 3.25, -1e-300])
    y = P.wrap(x)
    assert inside(y)
    assert np.allclose(np.cos(2 * np.pi * y), np.cos(2 * np.pi * x)) and np.allclose(
        np.sin(2 * np.pi * y), np.sin(2 * np.pi * x), atol=1e-12)  # the same point of the torus


# ------------------------------------------------------------------------------------------ regular, strata


def test_regular_grid_is_the_cell_centres_exactly():
    nx, ny = 3, 2
    want = [(Fraction(2 * c + 1, 2 * nx) - Fraction(1, 2), Fraction(2 * r + 1, 2 * ny) - Fraction(1, 2))
            for r in range(ny) for c in range(nx)]
    assert np.array_equal(P.regular(nx, ny), np.array([[float(x), float(y)] for x, y in want]))
    assert np.array_equal(P.regular(4, 4)[:4], [[-0.375, -0.375], [-0.125, -0.375], [0.125, -0.375], [0.375, -0.375]])
    assert np.array_equal(P.regular(1, 1), [[0.0, 0.0]])


@pytest.mark.parametrize("nx,ny", [(1, 1), (2, 2), (3, 3), (4, 3), (5, 7), (8, 8)])
def test_regular_grid_is_exactly_symmetric(nx, ny):
    p = P.regular(nx, ny)
    key = lambda a: sorted(map(tuple, a))  # noqa: E731
    assert key(p) == key(-p) == key(p * [-1, 1])
    assert P.make("regular", nx * ny, 0, nx=nx, ny=ny).tolist() == p.tolist()


def test_regular_of_a_count_is_the_grid_when_the_count_is_a_near_square_product():
    assert np.array_equal(P.regular(16), P.regular(4, 4))
    assert np.array_equal(P.regular(12), P.regular(4, 3))
    assert np.array_equal(P.regular(20), P.regular(5, 4))
    assert np.array_equal(P.make("regular", 9), P.regular(3, 3))


@given(st.integers(1, 500))
def test_rows_spread_n_cells_over_the_nearest_square_root_of_n_rows(n):
    counts = P.rows(n)
    assert sum(counts) == n
    assert abs(len(counts) - math.sqrt(n)) <= 0.5
    assert max(counts) - min(counts) <= 1


@given(st.integers(1, 80))
def test_strata_tile_the_pixel_with_equal_areas(n):
    box = P.strata(n)
    area = (box[:, 2] - box[:, 0]) * (box[:, 3] - box[:, 1])
    assert np.allclose(area, 1 / n, rtol=1e-12, atol=0)
    assert box[:, :2].min() == -0.5 and box[:, 2:].max() == 0.5
    centres = P.regular(n)  # inside their own cells
    assert np.all((box[:, :2] <= centres) & (centres < box[:, 2:]))


def _one_per_stratum(p: np.ndarray, box: np.ndarray) -> None:
    within = np.all((box[None, :, :2] <= p[:, None, :]) & (p[:, None, :] < box[None, :, 2:]), axis=2)
    assert within.sum(axis=0).tolist() == [1] * len(box)  # every stratum holds one point
    assert np.array_equal(np.argmax(within, axis=1), np.arange(len(box)))  # point i in stratum i


@given(st.integers(1, 70), st.integers(0, 2**32))
def test_jittered_has_exactly_one_point_per_stratum(n, seed):
    _one_per_stratum(P.jittered(n, seed), P.strata(n))


@given(st.integers(1, 9), st.integers(1, 9), st.integers(0, 2**32))
def test_jittered_grid_has_exactly_one_point_per_cell(nx, ny, seed):
    p = P.jittered(nx, ny, seed)
    _one_per_stratum(p, P.strata(nx, ny))
    assert np.array_equal(p, P.make("jittered", nx * ny, seed, nx=nx, ny=ny))


def test_jittered_points_are_uniform_within_their_strata():
    box = P.strata(10000)
    p = P.jittered(10000, 1)
    rel = (p - box[:, :2]) / (box[:, 2:] - box[:, :2])  # each point's place in its cell, in [0, 1)
    assert np.allclose(rel.mean(axis=0), 0.5, atol=0.01) and np.allclose(rel.var(axis=0), 1 / 12, atol=0.005)
    assert np.mean(rel > 0.999) < 0.003  # no pile-up at the cells' far edges (0.001 expected)


# ------------------------------------------------------------------------------------------ relaxation


def test_relaxation_of_one_point_is_the_centre():
    for seed in range(5):
        assert np.array_equal(P.relaxation(1, seed), [[0.0, 0.0]])


@pytest.mark.parametrize("n", FIGURE_4)
def test_relaxation_is_centred_on_the_pixel(n):
    assert np.allclose(relaxed(n).mean(axis=0), 0.0, atol=1e-12)


@pytest.mark.parametrize("n", FIGURE_4[1:])
def test_relaxation_spreads_the_figure_4_counts_further_than_random(n):
    d = P.min_distance(relaxed(n))
    assert d > median_random(P.min_distance, n, 0, count=9)
    # The hexagonal spacing bounds every pattern's; n = 3 reaches 0.76 of it, the others at least 0.88.
    assert 0.75 * P.hexagonal_spacing(n) <= d <= P.hexagonal_spacing(n)


@settings(max_examples=20)
@given(st.integers(2, 66), st.integers(0, 2**20))
def test_relaxation_has_a_larger_minimum_distance_than_the_median_random_pattern(n, seed):
    assert P.min_distance(P.relaxation(n, seed)) > median_random(P.min_distance, n, seed)


def test_relaxation_has_no_more_discrepancy_than_random_on_average():
    counts = FIGURE_4[1:]
    relax = np.mean([P.discrepancy(relaxed(n)) for n in counts])
    rand = np.mean([median_random(P.discrepancy, n, 0) for n in counts])
    assert relax <= rand


def test_relaxation_without_iterations_is_its_random_start_centred():
    p = P.relaxation(8, 3, iterations=0)
    assert np.allclose(p.mean(axis=0), 0.0, atol=1e-12)
    assert P.min_distance(p) < P.min_distance(P.relaxation(8, 3))


# ------------------------------------------------------------------------------------------ gaussian


def _truncated_cdf(x: float, sigma: float, radius: float) -> float:
    phi = lambda t: 0.5 * (1 + math.erf(t / (sigma * math.sqrt(2))))  # noqa: E731
    return (phi(x) - phi(-radius)) / (phi(radius) - phi(-radius))


@pytest.mark.parametrize("base", ["random", "jittered", "relaxation", "regular"])
def test_gaussian_maps_its_base_pattern_through_the_truncated_gaussian(base):
    sigma, radius = 0.4, 1.5
    u = P.make(base, 23, 5) + 0.5
    p = P.gaussian(23, 5, sigma, radius, base)
    assert inside(p, radius)
    cdf = np.vectorize(lambda x: _truncated_cdf(x, sigma, radius))(p)
    assert np.allclose(cdf, u, atol=1e-12, rtol=0)


def test_gaussian_samples_have_the_truncated_gaussians_spread():
    sigma, radius = 0.5, 1.5  # truncated at 3 sigma: sd = sigma sqrt(1 - 2 a phi(a) / (2 Phi(a) - 1)), a = 3
    a = radius / sigma
    density = math.exp(-a * a / 2) / math.sqrt(2 * math.pi)
    sd = sigma * math.sqrt(1 - 2 * a * density / math.erf(a / math.sqrt(2)))
    p = P.gaussian(20000, 11, sigma, radius)
    assert np.allclose(p.mean(axis=0), 0, atol=0.015)
    assert np.allclose(p.std(axis=0), sd, atol=0.01)


def test_gaussian_is_truncated_to_its_radius_even_when_wide():
    p = P.gaussian(500, 2, sigma=5.0, radius=0.5)
    assert inside(p, 0.5)
    assert p.std() > 0.27  # nearly uniform over the pixel (sd 0.289), as a wide Gaussian truncated is


# ------------------------------------------------------------------------------------------ metrics


def test_min_distance_known_values():
    assert P.min_distance(P.regular(2, 2)) == 0.5
    two = [[-0.45, 0.0], [0.45, 0.0]]
    assert math.isclose(P.min_distance(two), 0.1) and math.isclose(P.min_distance(two, torus=False), 0.9)
    assert P.min_distance([[0.1, 0.2]]) == 1.0 and P.min_distance([[0.1, 0.2]], torus=False) == math.inf
    corners = [[-0.5, -0.5], [0.4, 0.4]]  # 0.1 apart in x and y across the pixel's corner
    assert math.isclose(P.min_distance(corners), math.hypot(0.1, 0.1))


def test_discrepancy_of_single_points_by_hand():
    # One point at the centre of the unit square: the box [0, 1/2]^2 holds it (count 1) with area 1/4,
    # an excess of 3/4; the largest empty box, [0, 1/2) x [0, 1), has area 1/2, a shortfall of 1/2.
    assert P.discrepancy([[0.0, 0.0]]) == 0.75
    # At the corner (0, 0) of the unit square: the box [0, 0]^2 of area 0 holds it: 1.
    assert P.discrepancy([[-0.5, -0.5]]) == 1.0
    # At (1/4, 3/4) of the square: [0, 1/4] x [0, 3/4] holds it, area 3/16: 13/16; [0, 1) x [0, 3/4)
    # is empty with area 3/4: 3/4. So 13/16.
    assert P.discrepancy([[-0.25, 0.25]]) == 13 / 16


@pytest.mark.parametrize("nx,ny", [(1, 1), (2, 2), (3, 3), (4, 4), (8, 8), (2, 5), (7, 3), (10, 10)])
def test_discrepancy_of_regular_grids_as_theory_says(nx, ny):
    # The closed box up to the last cell centre holds every point with area (1 - 1/(2 nx))(1 - 1/(2 ny)),
    # and no box does worse, so D* = 1 - (1 - 1/(2 nx))(1 - 1/(2 ny)) exactly. For the m x m grid that
    # is 1/m - 1/(4 m**2) < 1/sqrt(n): a lattice's discrepancy falls only as n**(-1/2), against
    # O(log n / n) for low-discrepancy sets.
    want = 1 - (1 - 1 / (2 * nx)) * (1 - 1 / (2 * ny))
    got = P.discrepancy(P.regular(nx, ny))
    assert math.isclose(got, want, rel_tol=1e-12)
    assert got <= 1 / (2 * nx) + 1 / (2 * ny)
    if nx == ny:
        assert got < 1 / math.sqrt(nx * ny) or nx == 1


def _naive_discrepancy(p: np.ndarray) -> float:
    """The same supremum by explicit loops over the candidate corners (the points' coordinates and 1)."""
    u = (p + 0.5).tolist()
    n = len(u)
    best = 0.0
    for a in {x for x, _ in u} | {1.0}:
        for b in {y for _, y in u} | {1.0}:
            closed = sum(1 for x, y in u if x <= a and y <= b)
            open_ = sum(1 for x, y in u if x < a and y < b)
            best = max(best, closed / n - a * b, a * b - open_ / n)
    return best


def _local(p: np.ndarray, a: float, b: float) -> float:
    u = p + 0.5
    return abs(np.count_nonzero((u[:, 0] < a) & (u[:, 1] < b)) / len(p) - a * b)


# Points on a coarse grid of coordinates, so that shared coordinates and points (ties) are common.
coarse = st.lists(st.tuples(st.integers(0, 7), st.integers(0, 7)), min_size=1, max_size=12).map(
    lambda c: np.array(c, dtype=np.float64) / 8 - 0.5)


@given(coarse)
def test_discrepancy_matches_the_loops_and_bounds_every_box(p):
    d = P.discrepancy(p)
    assert math.isclose(d, _naive_discrepancy(p), rel_tol=1e-12, abs_tol=1e-15)
    # The supremum over boxes [0, a) x [0, b): corners just past or just short of the grid approach it.
    grid = sorted({*np.round(p.ravel() + 0.5, 12).tolist(), 1.0})
    near = [max(min(g + s, 1.0), 0.0) for g in grid for s in (-1e-9, 1e-9)]
    local = [_local(p, a, b) for a in near for b in near]
    assert max(local) <= d + 1e-12
    assert max(local) >= d - 1e-8


@given(st.integers(1, 30), st.integers(0, 2**32))
def test_discrepancy_is_at_least_half_over_n_and_at_most_one(n, seed):
    d = P.discrepancy(P.uniform_random(n, seed))
    assert 1 / (2 * n) <= d + 1e-15 and d <= 1.0  # 1/(2n) already bounds the x projection's discrepancy


# ------------------------------------------------------------------------------------------ make


def test_make_rejects_unknown_names_with_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown pattern 'poisson'.*known: gaussian, jittered, multisample, random, "
                                         r"regular, relaxation"):
        P.make("poisson", 4)
    with pytest.raises(ValueError, match=r"did you mean 'relaxation'"):
        P.make("relaxaton", 4)


@pytest.mark.parametrize("name,options,message", [
    ("relaxation", {"iteration": 3}, r"pattern 'relaxation' has no option 'iteration' \(did you mean 'iterations'"),
    ("random", {"sigma": 1.0}, r"pattern 'random' has no option 'sigma'; its options: none"),
    ("jittered", {"nx": 2, "sigma": 1, "seed2": 3}, r"pattern 'jittered' has no options 'sigma', 'seed2'"),
    ("gaussian", {"radius": 1.0, "support": 3.0}, r"has no option 'support'; its options: sigma, radius, base"),
    ("relaxation", {"iterations": -1}, r"pattern 'relaxation': iterations must be an integer >= 0, got -1"),
    ("relaxation", {"iterations": 2.0}, r"iterations must be an integer >= 0, got 2.0"),
    ("gaussian", {"sigma": 0.0}, r"pattern 'gaussian': sigma must be a finite number > 0, got 0.0"),
    ("gaussian", {"base": "gaussian"}, r"'gaussian': base must be one of jittered, random, regular, relaxation"),
    ("regular", {"nx": 3}, r"pattern 'regular': give both nx and ny"),
    ("jittered", {"nx": 3, "ny": 3}, r"pattern 'jittered': nx \* ny = 9 is not n = 8"),
])
def test_make_rejects_unknown_and_invalid_options_naming_them(name, options, message):
    with pytest.raises(ValueError, match=message) as info:
        P.make(name, 8, 0, **options)
    assert isinstance(info.value, ArchsimError)  # reported as one line by the command line
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("call", [lambda: P.make("random", 0), lambda: P.make("random", True),
                                  lambda: P.make("random", 4, -1), lambda: P.make("regular", 4, -1),
                                  lambda: P.jittered(2, 2, 2, 2), lambda: P.regular(2, 2, 2)])
def test_bad_counts_seeds_and_shapes_are_errors(call):
    with pytest.raises(GeneratorError):
        call()


# ------------------------------------------------------------------------------------------ files


@pytest.mark.parametrize("name", sorted(P.PATTERNS))
def test_save_and_load_round_trip_exactly(tmp_path, name):
    p = P.make(name, 16 if name == "multisample" else 23, 9)
    path = tmp_path / f"{name}.npz"
    P.save(p, path)
    q = P.load(path)
    assert q.dtype == np.float64 and np.array_equal(q.view(np.int64), p.view(np.int64))  # bit for bit


def test_load_rejects_a_file_that_is_not_a_pattern(tmp_path):
    np.savez(tmp_path / "other.npz", points=np.zeros((3, 2)), extra=np.zeros(1))
    with pytest.raises(GeneratorError, match=r"one array named 'points', found \['extra', 'points'\]"):
        P.load(tmp_path / "other.npz")
    np.savez(tmp_path / "shape.npz", points=np.zeros((3, 3)))
    with pytest.raises(GeneratorError, match=r"must be an \(n, 2\) array"):
        P.load(tmp_path / "shape.npz")


@pytest.mark.parametrize("name", ["relaxation", "gaussian"])
def test_plot_writes_a_png(tmp_path, name):
    path = tmp_path / f"{name}.png"
    P.plot(P.make(name, 16, 1), path, name=name)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000


def test_the_multisample_pattern_samples_where_the_multisample_framebuffer_does():
    """Pass i's pixels sample at -p_i from their centres: (x_i, y_i) / 8 pixels from the lower left corner."""
    from archsim.core.config import DEFAULT_SAMPLE_POSITIONS

    for n, table in DEFAULT_SAMPLE_POSITIONS.items():
        p = P.make("multisample", n)
        assert np.array_equal(0.5 - p, np.array(table) / 8)
    assert np.array_equal(P.make("multisample", 1), np.zeros((1, 2)))
    with pytest.raises(GeneratorError, match="has tables for 2, 4, 8, 16 samples"):
        P.make("multisample", 3)


def test_both_methods_passes_interleave_with_the_framebuffer_samples():
    """4 samples per pixel in each of 4 passes ("both"): with the 4-sample table as the pass offsets too,
    the 16 effective positions clump onto sums of pairs (9 distinct points, 4 at the centre, 12 on or
    beyond the pixel's edge); interleaved, they are 16 distinct points inside the pixel, centred on it,
    with 16 distinct x and 16 distinct y (16-rooks)."""
    samples = P.framebuffer_offsets(4)
    clumped = P.effective_positions(samples, P.make("multisample", 4))
    assert len(np.unique(clumped, axis=0)) == 9 and not inside(clumped)
    e = P.effective_positions(samples, P.make("multisample", 4, interleave=4))
    assert e.shape == (16, 2)
    assert len(np.unique(e, axis=0)) == 16
    assert len(np.unique(e[:, 0])) == 16 and len(np.unique(e[:, 1])) == 16
    assert inside(e) and np.allclose(e.mean(axis=0), 0.0)
    assert P.min_distance(e, torus=False) > P.min_distance(clumped, torus=False) == 0.0
    assert np.allclose(e * 32 % 2, 1.0)  # odd 32nds of the pixel from its corner: a quarter of the table's spacing


@given(st.sampled_from([2, 4, 8, 16]), st.sampled_from([2, 4, 8, 16]))
def test_interleaved_passes_give_samples_times_passes_distinct_positions(m, n):
    e = P.effective_positions(P.framebuffer_offsets(m), P.make("multisample", n, interleave=m))
    assert len(np.unique(np.round(e * 1024), axis=0)) == m * n
    # each sample's n positions stay in its own cell: within half a cell (1/c pixel wide) of it
    cells = len(np.unique(P.framebuffer_offsets(m)[:, 0]))
    moved = np.abs(e.reshape(n, m, 2) - P.framebuffer_offsets(m)[None])
    assert np.all(moved <= 0.5 / cells)


def test_interleave_needs_a_table():
    with pytest.raises(GeneratorError, match="interleave: the multisample tables are for 2, 4, 8, 16 samples, not 3"):
        P.make("multisample", 4, interleave=3)
