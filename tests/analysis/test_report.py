"""archsim report (archsim/analysis/report.py): a tiny two-config sweep reported in HTML and Markdown with
every plot, and the fits and fronts the plots rest on."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from archsim.analysis.report import fit_slope, load, pareto_front, report
from archsim.analysis.sweep import run_sweep
from archsim.tools.cli import main

ROOT = Path(__file__).resolve().parents[2]
SECTIONS = ("Headline findings", "Frame time against samples", "Architectures compared", "Error against samples",
            "Speed against error", "Utilization and bandwidth", "Images", "Fitted error slopes", "Points")


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    spec = folder / "two.toml"
    configs = [str(ROOT / "configs" / c) for c in ("vgx.toml", "vgx-base.toml")]
    spec.write_text(f'name = "two"\ndescription = "polygons at 24x24 on two machines"\nconfigs = {configs!r}\n'
                    'technique = "antialias"\n[options]\nscene = "polygons"\nsize = 24\n'
                    '[grid]\nsamples = [1, 4, 16]\npattern = ["regular", "jittered"]\n'.replace("'", '"'))
    summary = run_sweep(spec, folder / "out", workers=2, progress=False)
    assert not summary.failed
    return folder / "out"


@pytest.fixture(scope="module")
def reported(swept, tmp_path_factory):
    """The sweep's report, made once (21 plots: about 25 s) for the tests that read it; (folder, stdout)."""
    import contextlib
    import io

    folder, out = tmp_path_factory.mktemp("reported") / "r", io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["report", str(swept), "-o", str(folder)]) == 0
    return folder, out.getvalue()


def test_report_has_every_plot_in_html_and_markdown(swept, reported):
    folder, stdout = reported
    page = (folder / "index.html").read_text()
    md = (folder / "report.md").read_text()
    for heading in SECTIONS:
        assert f"<h2>{heading}</h2>" in page and f"## {heading}" in md, heading
    figures = re.findall(r"!\[[^\]]*\]\((figure-\d+\.png)\)", md)
    # per config: frame time and strips of one pattern (jittered); one comparison per pattern; one
    # error plot per config; one Pareto plot (one scene); one utilization plot per config; and each
    # distinct timeline of the 12 points (identical ones once)
    assert len(figures) == 2 + 2 + 2 + 2 + 1 + 2 + distinct_timelines(swept)
    assert md.count("## Costliest draw calls: point") == 12 and "## Bandwidth per memory, per point" in md
    assert page.count('<img alt="figure') == len(figures) and page.count("data:image/png;base64,") == len(figures)
    for f in figures:
        assert (folder / f).stat().st_size > 1000
    # every caption names its config and trace
    captions = re.findall(r"\*Figure \d+\.\* (.*)", md)
    assert len(captions) == len(figures) and all("config" in c and "antialias" in c for c in captions)
    assert "archsim report" in stdout


def distinct_timelines(folder: Path) -> int:
    from archsim.analysis.run_report import same_timeline, timeline_data
    from archsim.tools.stats import load_stats

    seen = []
    for key in sorted(p.name for p in (folder / "points").iterdir()):
        data = timeline_data(load_stats(folder / "points" / key))
        if not any(same_timeline(d, data) for d in seen):
            seen.append(data)
    return len(seen)


def test_identical_timelines_are_shown_once_and_named_together(tmp_path):
    """A regular pattern has no use for its seed: two seeds are two points of the same work, cycle for
    cycle, so the report draws their timeline once and its caption names the other point; each keeps
    its own table of draw calls."""
    spec = tmp_path / "seeds.toml"
    spec.write_text(f'name = "seeds"\nconfigs = ["{ROOT / "configs" / "vgx.toml"}"]\ntechnique = "antialias"\n'
                    '[options]\nscene = "polygons"\nsize = 16\nsamples = 4\npattern = "regular"\n'
                    '[grid]\nseed = [0, 1]\n')
    assert not run_sweep(spec, tmp_path / "out", workers=1, progress=False).failed
    assert distinct_timelines(tmp_path / "out") == 1
    report(tmp_path / "out", tmp_path / "r")
    md = (tmp_path / "r" / "report.md").read_text()
    assert md.count("## Where the cycles go: point") == 1
    keys = sorted(p.name[:10] for p in (tmp_path / "out" / "points").iterdir())
    caption = next(line for line in md.splitlines() if line.startswith("*Figure") and "Each unit's share" in line)
    assert "The same timeline, cycle for cycle, as 1 other point" in caption
    assert sum(f"point {k} (" in caption for k in keys) == 1  # the other point, by its label
    assert md.count("## Costliest draw calls: point") == 2 and "timeline is point" in md


def test_report_points_table_and_slopes(swept, reported):
    _, points = load(swept)
    assert len(points) == 12 and all(p.error and p.error["rmse"] > 0 for p in points)
    assert {p.config for p in points} == {str(ROOT / "configs" / c) for c in ("vgx.toml", "vgx-base.toml")}
    # software accumulation (vgx-base) is slower at every sample count, by more as passes grow
    by = {(Path(p.config).name, p.options["pattern"], p.samples): p.seconds for p in points}
    ratios = [by[("vgx-base.toml", "jittered", n)] / by[("vgx.toml", "jittered", n)] for n in (1, 4, 16)]
    assert all(r > 1 for r in ratios)
    md = (reported[0] / "report.md").read_text()
    table = md.split("## Points\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in table.splitlines() if line.startswith("| ") and "vgx" in line and "toml |" in line]
    assert len([r for r in rows if re.match(r"\| [0-9a-f]{10} \|", r)]) == 12


def test_report_of_a_folder_that_is_not_a_sweep_is_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not an archsim sweep folder" in err[0]


@given(st.floats(-2.0, -0.1), st.floats(0.1, 100.0))
def test_fit_slope_recovers_a_power_law(slope, scale):
    n = [1, 4, 16, 64, 256]
    fit = fit_slope(n, [scale * x ** slope for x in n])
    assert fit.slope == pytest.approx(slope, abs=1e-9) and fit.ci95 < 1e-6 and fit.points == 5


def test_fit_slope_needs_four_positive_errors_and_gives_its_interval():
    assert fit_slope([1, 4, 16], [3.0, 2.0, 1.0]) is None and fit_slope([1, 4, 16, 64], [0.0, 3.0, 2.0, 1.0]) is None
    fit = fit_slope([1, 4, 16, 64], [8.0, 4.5, 1.9, 1.0])
    assert fit.ci95 > 0 and fit.points == 4
    # the interval is Student's t (2 degrees of freedom: 4.303) times the slope's standard error
    x, y = [math.log(v) for v in (1, 4, 16, 64)], [math.log(v) for v in (8.0, 4.5, 1.9, 1.0)]
    mx, my = sum(x) / 4, sum(y) / 4
    b = sum((a - mx) * (c - my) for a, c in zip(x, y)) / sum((a - mx) ** 2 for a in x)
    resid = [c - my - b * (a - mx) for a, c in zip(x, y)]
    se = math.sqrt(sum(r * r for r in resid) / 2 / sum((a - mx) ** 2 for a in x))
    assert fit.slope == pytest.approx(b) and fit.ci95 == pytest.approx(4.303 * se)


@given(st.lists(st.tuples(st.floats(0.1, 100), st.floats(0.1, 100)), min_size=1, max_size=30))
def test_pareto_front_is_exactly_the_undominated_points(pts):
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    front = set(pareto_front(xs, ys))

    def dominated(i):
        return any((xs[j] <= xs[i] and ys[j] <= ys[i]) and (xs[j] < xs[i] or ys[j] < ys[i]) for j in range(len(pts)))

    for i in range(len(pts)):
        if dominated(i):
            assert i not in front
    # every undominated value pair is represented once (duplicates of one pair count once)
    assert {(xs[i], ys[i]) for i in front} == {(xs[i], ys[i]) for i in range(len(pts)) if not dominated(i)}
    assert not math.isnan(sum(xs))


def test_the_headline_table_is_computed_from_the_points(swept, reported):
    """The report opens with its findings: the hardware/software ratio and the lowest error are the
    points' own figures, not typed text."""
    _, points = load(swept)
    md = (reported[0] / "report.md").read_text()
    head = md.split("## Headline findings\n", 1)[1].split("\n## ", 1)[0]
    by = {(Path(p.config).name, p.options["pattern"], p.samples): p for p in points}
    ratio = by[("vgx-base.toml", "regular", 16)].seconds / by[("vgx.toml", "regular", 16)].seconds
    ratio_j = by[("vgx-base.toml", "jittered", 16)].seconds / by[("vgx.toml", "jittered", 16)].seconds
    assert re.search(rf"vgx is ({ratio:.1f}|{ratio_j:.1f})x faster at 16 samples", head), head
    best = min(points, key=lambda p: p.error["rmse"])
    assert f"{best.error['rmse']:.2f} levels rms" in head
    assert "fewer than 4 sample counts" in head  # 1, 4 and 16 samples: no slope is fitted


# ------------------------------------------------------------------------------ methods compared

from archsim.analysis import report as R  # noqa: E402


def point(key, raster=1, seconds=1e-3, rmse=1.0, config="vgx.toml", technique="antialias", overrides=(), **options):
    """A synthetic finished point: raster.samples in its resolved config, options as given (scene polygons)."""
    return R.Point(key=key, config=config, overrides=list(overrides) + [f"raster.samples={raster}"],
                   technique=technique, options={"scene": "polygons", **options}, timing={"timing.seconds": seconds},
                   totals={}, error=None if rmse is None else {"rmse": rmse}, frames=[Path("frame-0000.png")],
                   meta={}, machine={"raster": {"samples": raster}})


@pytest.mark.parametrize("raster,options,method,passes,samples", [
    (1, {"samples": 1, "single_pass": True}, "point sampling", 1, 1),
    (1, {"samples": 1}, "point sampling", 1, 1),               # one pass accumulated is still one pass
    (4, {"samples": 1, "single_pass": True}, "multisample", 1, 4),
    (16, {"samples": 1, "single_pass": True}, "multisample", 1, 16),
    (1, {"samples": 16}, "accumulation", 16, 16),
    (4, {"samples": 4, "interleave": 4}, "both", 4, 16),
    (4, {"frames": 8}, "both", 8, 32),                         # motion blur's pass count is frames
])
def test_method_and_effective_samples_come_from_raster_samples_and_passes(raster, options, method, passes, samples):
    p = point("k", raster, **options)
    assert (p.method, p.passes, p.raster_samples, p.samples) == (method, passes, raster, samples)


def test_a_point_without_a_resolved_config_is_point_sampled_over_its_passes():
    p = point("k", 1, samples=8)
    p.machine = {}
    assert (p.raster_samples, p.samples, p.method) == (1, 8, "accumulation")
    assert R.samples_axis([p]) == "samples per pixel (passes)"  # the label every older report has
    assert R.samples_axis([p, point("m", 4, samples=1)]) == "effective samples per pixel (raster.samples x passes)"


def methods_of_one_scene(times=None, errors=None):
    """Point sampling, multisample 4 and 16, accumulation 4 and 16, both 4 x 4 with and without interleave."""
    specs = [("pt", 1, {"samples": 1, "single_pass": True}), ("ms4", 4, {"samples": 1, "single_pass": True}),
             ("ms16", 16, {"samples": 1, "single_pass": True}), ("acc4", 1, {"samples": 4}),
             ("acc16", 1, {"samples": 16}), ("both", 4, {"samples": 4, "interleave": 4}),
             ("clump", 4, {"samples": 4})]
    times, errors = times or {}, errors or {}
    return [point(k, r, times.get(k, 1e-3), errors.get(k, 1.0), pattern="multisample", **o) for k, r, o in specs]


def test_method_series_are_one_per_method_named_by_what_tells_them_apart():
    series = R.method_series(methods_of_one_scene())
    assert list(series) == ["point sampling", "multisample", "accumulation", "both (interleave=4)",
                            "both (without interleave)"]
    assert [p.key for p in series["multisample"]] == ["ms4", "ms16"]  # raster.samples 4 and 16: one series
    assert [p.samples for p in series["accumulation"]] == [4, 16]
    # points of two scenes and two configs stay apart
    other = [point("cb", 4, scene="checkerboard", samples=1, single_pass=True),
             point("re", 4, config="reality-engine.toml", samples=1, single_pass=True)]
    grouped = R._by_scene_and_config(methods_of_one_scene() + other)
    assert sorted(len(c) for c in grouped.values()) == [1, 2]


def test_where_each_method_wins_is_computed_with_ties_and_margins():
    times = {"pt": 1e-4, "ms4": 2e-4, "ms16": 4e-4, "acc4": 8e-4, "acc16": 3.2e-3, "both": 2e-3, "clump": 2e-3}
    errors = {"pt": 16.0, "ms4": 6.0, "acc4": 6.0, "ms16": 3.0, "acc16": 3.0, "both": 2.5, "clump": 5.0}
    wins = R.method_wins(methods_of_one_scene(times, errors))
    at = {e["samples"]: e for e in wins}
    assert at[4]["fastest"] == ["multisample"] and at[4]["next"] == ["accumulation"]
    assert at[4]["next_s"] / at[4]["fastest_s"] == pytest.approx(4.0)
    assert sorted(at[4]["least"]) == ["accumulation", "multisample"] and at[4]["next_least"] is None  # a tie
    assert at[16]["fastest"] == ["multisample"]
    assert at[16]["next"] == ["both (interleave=4)", "both (without interleave)"]  # tied for second
    assert at[16]["least"] == ["both (interleave=4)"] and at[16]["next_rmse"] == 3.0
    assert 1 not in at  # one method alone at 1 sample: nothing to compare
    assert at[None]["front"] == [("point sampling", 1), ("multisample", 4), ("multisample", 16),
                                 ("both (interleave=4)", 16)]
    memory = {("vgx.toml", "multisample", 4, (8, 0, 0, 32, 0)): ["polygons"],
              ("vgx.toml", "multisample", 4, (8, 0, 0, 32, 8)): ["all-at-once"],
              ("vgx.toml", "accumulation", 4, (8, 3, 1, 0, 8)): ["polygons", "all-at-once"]}
    rows = dict(R.method_headline_rows(wins, memory))
    memory_row = next(v for k, v in rows.items() if k.startswith("memory per pixel on vgx (bytes"))
    assert memory_row == "multisample at 4: 40; accumulation at 4: 20"  # the least over the scenes
    assert rows["where multisample wins"].startswith("fastest in 2 and least error in 1 of 2 comparisons")
    assert rows["where both (interleave=4) wins"].startswith("fastest in 0 and least error in 1 of 2")
    assert rows["where accumulation wins"].startswith("fastest in 0 and least error in 1 of 2")
    assert rows["largest speed-up at equal samples"].startswith("multisample 5.0x faster than both (interleave=4) "
                                                                "= both (without interleave) at 16 samples")
    head, table = R.wins_table(wins)
    assert [r[2] for r in table] == ["4", "16", "Pareto front"]
    assert table[0][3] == "multisample 0.2 ms, 4.0x faster than accumulation"
    assert (R._margin(1.003), R._margin(1.2)) == ("0.3%", "1.2x")  # small margins as percentages
    assert table[1][4] == "both (interleave=4) 2.50 levels, 1.2x less than multisample = accumulation"


@given(st.lists(st.tuples(st.floats(1e-5, 1.0), st.floats(0.1, 100.0)), min_size=7, max_size=7))
def test_method_wins_fastest_least_and_front_agree_with_the_points(values):
    """Whatever the times and errors: the fastest and the least error at each count are the minima, every
    other method there is no better, and the front holds no dominated point and dominates every other."""
    keys = ["pt", "ms4", "ms16", "acc4", "acc16", "both", "clump"]
    ps = methods_of_one_scene(dict(zip(keys, (v[0] for v in values))), dict(zip(keys, (v[1] for v in values))))
    names = {p.key: n for n, s in R.method_series(ps).items() for p in s}
    for e in R.method_wins(ps):
        if e["samples"] is None:
            on = [p for p in ps if (names[p.key], p.samples) in e["front"]]
            for p in ps:
                beaten_by = [q for q in on if q.seconds <= p.seconds and q.error["rmse"] <= p.error["rmse"]
                             and (q.seconds < p.seconds or q.error["rmse"] < p.error["rmse"])]
                assert not (p in on and beaten_by)
                assert p in on or beaten_by or any(q.seconds == p.seconds and q.error["rmse"] == p.error["rmse"]
                                                   for q in on)
            continue
        here = [p for p in ps if p.samples == e["samples"]]
        assert e["fastest_s"] == min(p.seconds for p in here)
        assert e["least_rmse"] == min(p.error["rmse"] for p in here)
        assert all(names[p.key] in e["fastest"] for p in here if p.seconds == e["fastest_s"])
        if e["next"]:
            assert e["next_s"] == min(p.seconds for p in here if not R._same(p.seconds, e["fastest_s"]))


def test_memory_per_pixel_and_traffic_per_frame_come_from_the_config_and_stats():
    machine = {"raster": {"samples": 4}, "framebuffer": {"double_buffered": True, "depth_bits": 24, "stencil_bits": 8},
               "accum": {"bits": 24}}
    p = point("k", 4, samples=4, interleave=4)
    p.machine, p.frames = machine, [Path("a.png"), Path("b.png")]
    doc = {"run": {"sample_memory": {"bytes_per_pixel": 32}},
           "totals": {"accumulation_buffer.accumulate_ops": 4, "memory.colour.bytes_moved": 4000,
                      "memory.accum.bytes_moved": 1000, "memory.colour.bandwidth": 1.0,
                      "multisample.sample_bytes_read": 600, "multisample.sample_bytes_written": 400}}
    assert R.memory_per_pixel(p, doc) == {"colour": 8, "z": 0, "stencil": 0, "sample memory": 32,
                                          "accumulation buffer": 12}
    assert R.traffic_per_frame(p, doc) == {"colour": 2000, "accum": 500, "of which samples": 500}
    single = point("s", 1, samples=1, single_pass=True)
    single.machine = {**machine, "raster": {"samples": 1}}
    assert R.memory_per_pixel(single, {"run": {}, "totals": {}}) == {
        "colour": 8, "z": 3, "stencil": 1, "sample memory": 0, "accumulation buffer": 0}


def test_a_sweep_without_a_multisample_framebuffer_has_no_methods_section(reported):
    md = (reported[0] / "report.md").read_text()
    assert "Methods compared" not in md and "Where each method wins" not in md
    assert "effective samples" not in md  # the samples axis is the passes, as it was


@pytest.fixture(scope="module")
def methods_swept(tmp_path_factory):
    """Two tiny sweeps of the four methods on reality-engine.toml: polygons and the checkerboard at 16x16."""
    folder = tmp_path_factory.mktemp("methods")
    outs = []
    for scene in ("polygons", "checkerboard"):
        spec = folder / f"{scene}.toml"
        spec.write_text(f'configs = ["{ROOT / "configs" / "reality-engine.toml"}"]\ntechnique = "antialias"\n'
                        f'[options]\nscene = "{scene}"\nsize = 16\npattern = "multisample"\n'
                        + ('squares = 4\n' if scene == "checkerboard" else "")
                        + '[overrides]\n"raster.samples" = [1, 4]\n'
                        '[[parts]]\nsamples = [1]\nsingle_pass = [true]\n[[parts]]\nsamples = [4]\n'
                        '[[parts]]\nsamples = [4]\ninterleave = [4]\n'
                        '[[exclude]]\n"raster.samples" = [1]\ninterleave = [4]\n')
        assert not run_sweep(spec, folder / scene, workers=2, progress=False).failed
        outs.append(folder / scene)
    return outs


def test_a_report_over_two_sweeps_compares_the_methods_from_their_points(methods_swept, tmp_path):
    out = R.report(methods_swept, tmp_path / "r", name="methods")
    md = (out / "report.md").read_text()
    assert md.startswith("# archsim sweep report: methods\n")
    for heading in ("Methods compared: frame time and error against samples", "Methods compared: speed against error",
                    "Where each method wins", "Memory per pixel", "Bandwidth per frame"):
        assert f"## {heading}" in md, heading
    points = [p for f in methods_swept for p in load(f)[1]]
    assert sorted(p.method for p in points) == sorted(["point sampling", "multisample", "accumulation", "both",
                                                        "both"] * 2)
    head, rows = R.wins_table(R.method_wins(points))
    table = md.split("## Where each method wins\n", 1)[1].split("\n## ", 1)[0]
    for r in rows:  # the page's table is the one computed from the loaded points
        assert "| " + " | ".join(r) + " |" in table
    assert len([r for r in rows if r[2] == "4"]) == 2  # multisample 4 against accumulation 4, on each scene
    # effective samples on the samples axis: the both point (4 x 4 = 16) in the points table
    assert re.search(r"\| 16 \| both \| 4 x 4 \|", md)
