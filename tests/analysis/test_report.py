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
