"""The shipped figure traces (traces/fig*) are what traces/make_figures.py makes, they read back and run,
and reports/figures/README.md lists only images that exist."""

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

from archsim.core.config import load_config
from archsim.machine import Machine
from archsim.core.outputs import read_png
from archsim.core.trace import read_trace

ROOT = Path(__file__).resolve().parent.parent
TRACES = ROOT / "traces"
FIGURES = ROOT / "reports" / "figures"


def _module():
    script = TRACES / "make_figures.py"
    spec = importlib.util.spec_from_file_location("make_figures", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MF = _module()
NAMES = [name for name, *_ in MF.TRACES]


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("figures")
    MF.write_traces(folder)
    return folder


def test_shipped_fig_files_are_exactly_what_make_figures_writes(regenerated):
    made = sorted(p.name for p in regenerated.iterdir())
    shipped = sorted(p.name for p in TRACES.glob("fig*") if p.suffix in (".jsonl", ".npz"))
    assert made == shipped, "run `python traces/make_figures.py`"
    for name in made:
        new, old = regenerated / name, TRACES / name
        if name.endswith(".jsonl"):
            assert new.read_bytes() == old.read_bytes(), f"traces/{name} is stale: run `python traces/make_figures.py`"
        else:  # compressed bytes depend on the zlib build; the arrays must be identical
            with np.load(new, allow_pickle=False) as a, np.load(old, allow_pickle=False) as b:
                assert a.files == b.files, name
                for k in a.files:
                    assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), f"traces/{name}: {k}"


def test_the_listed_traces_cover_the_figures_asked_for():
    assert {"fig2-point-sampled", "fig3-3x3", "fig3-23-relaxation", "fig7-motion-23", "fig9-dof-23",
            "fig12-environment-24"} <= set(NAMES)
    assert {f"fig6-checkerboard-{n}-{f}" for n in (1, 4, 16, 64) for f in ("box", "gaussian")} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_every_shipped_trace_reads_back(name):
    trace = read_trace(TRACES / f"{name}.jsonl")
    assert tuple(trace.window) == (256, 256)
    assert sum(c.name == "swap" for c in trace.commands) == 1


def test_figure4_patterns_load():
    from archsim.generators import patterns as P

    for n in MF.FIG4_COUNTS:
        p = P.load(TRACES / f"fig4-relaxation-{n}.npz")
        assert p.shape == (n, 2) and np.all(np.abs(p) <= 0.5)


@pytest.mark.parametrize("name", ["fig2-point-sampled", "fig7-motion-23", "fig12-environment-24"])
def test_a_small_trace_runs_on_the_vgx_and_gives_the_shipped_image(name):
    frames = []
    Machine(load_config(ROOT / "configs" / "vgx.toml"), read_trace(TRACES / f"{name}.jsonl")).run(
        lambda i, rgba: frames.append(rgba.copy()))
    assert len(frames) == 1
    assert np.array_equal(frames[0][..., :3], read_png(FIGURES / f"{name}.png")), \
        f"reports/figures/{name}.png is stale: run `python traces/make_figures.py`"


def test_every_image_in_the_figures_readme_exists():
    text = (FIGURES / "README.md").read_text(encoding="utf-8")
    images = re.findall(r"\]\(([^)]+\.png)\)", text)
    assert len(images) >= len(NAMES) + len(MF.FIG4_COUNTS)
    for img in images:
        assert (FIGURES / img).is_file(), img
    for name in NAMES:
        assert f"({name}.png)" in text, f"{name}.png is not listed"
    for n in MF.FIG4_COUNTS:
        assert f"(fig4-relaxation-{n}.png)" in text
    for link in re.findall(r"\]\((\.\./\.\./[^)]+)\)", text):
        assert (FIGURES / link).resolve().is_file(), link


def test_the_readme_headline_is_computed_from_the_runs():
    """The figures README opens with findings computed from each run's totals: the fastest and slowest
    trace, the bottleneck count, Figure 6's filters against the box and Figure 11's time a pass."""
    results = {}
    for k, (name, *_rest) in enumerate(MF.TRACES):
        passes = 66 if name.startswith("fig11") else 1 + k
        seconds = 0.5 if name == "fig6-checkerboard-64-convolution" else 0.010 + 0.001 * k
        results[name] = ("", 0.0, {"timing.seconds": seconds, "timing.accum_share": 0.01 * k,
                                   "timing.bottleneck": "image_engine[3]" if k % 3 == 0 else "geometry_engine"}, passes)
    rows = dict(MF.headline(results, {n: MF.fig4_pattern(n) for n in (1, 2, 66)}))
    assert rows["modelled frame time"].startswith("10.0 ms (fig2-point-sampled) to 500.0 ms "
                                                  "(fig6-checkerboard-64-convolution, bottleneck")
    n = len(MF.TRACES)
    assert rows["bottleneck"] == f"geometry_engine in {n - (n + 2) // 3} of {n}; image_engine in {(n + 2) // 3} of {n}"
    box = results["fig6-checkerboard-64-box"][2]["timing.seconds"]
    assert f"convolution 500.0 ms ({100 * (0.5 / box - 1):+.1f}%)" in rows["Figure 6's filters at 64 samples"]
    fig11 = results["fig11-all-at-once-66"][2]["timing.seconds"]
    assert rows["Figure 11 (all at once)"].startswith(f"{1e3 * fig11 / 66:.3f} ms a pass over 66 passes")
    assert rows["Figure 4 patterns"].startswith("least distance 0.707 pixel at n = 2")
