"""stats.txt, archsim stats diff, archsim report RUN_DIR, a sweep of given traces (reports/sweeps/captures.toml's
kind), and the precision notice of archsim run."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from archsim.analysis.run_report import segments, unit_states
from archsim.analysis.sweep import SweepError, load_sweep, run_sweep
from archsim.tools.cli import main

ROOT = Path(__file__).resolve().parents[2]
TRACE = ROOT / "traces" / "captured" / "antialias.jsonl"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    for config in ("vgx", "vgx-base"):
        assert main(["run", str(ROOT / "configs" / f"{config}.toml"), str(TRACE), "-o", str(folder / config)]) == 0
    return folder


def test_stats_txt_has_one_line_per_figure_with_unit_and_description(runs):
    doc = json.loads((runs / "vgx" / "stats.json").read_text())
    lines = [line for line in (runs / "vgx" / "stats.txt").read_text().splitlines() if not line.startswith("#")]
    names = [line.split()[0] for line in lines]
    assert len(names) == len(set(names)) and set(doc["totals"]) <= set(names)
    line = next(line for line in lines if line.startswith("timing.ticks "))
    assert re.fullmatch(rf"timing\.ticks +{doc['totals']['timing.ticks']} ticks +# .+", line)
    assert any(n.startswith("frame[0].pass[7].") for n in names)  # 8 passes


def test_stats_diff_lists_what_differs_with_the_ratio(runs, capsys):
    assert main(["stats", "diff", str(runs / "vgx"), str(runs / "vgx-base" / "stats.json")]) == 0
    out = capsys.readouterr().out.splitlines()
    a = json.loads((runs / "vgx" / "stats.json").read_text())["totals"]["timing.ticks"]
    b = json.loads((runs / "vgx-base" / "stats.json").read_text())["totals"]["timing.ticks"]
    row = next(line for line in out if line.startswith("timing.ticks "))
    assert row.split()[1:4] == [str(a), str(b), f"{b / a:.4g}"]
    assert main(["stats", "diff", str(runs / "vgx"), str(runs / "vgx")]) == 0
    assert "have the same figures" in capsys.readouterr().out
    assert main(["stats", "diff", str(runs / "vgx"), str(TRACE)]) == 2
    assert "not valid JSON" in capsys.readouterr().err


def test_run_report_has_the_timeline_the_costliest_draws_and_bandwidth(runs, tmp_path, capsys):
    assert main(["report", str(runs / "vgx"), "-o", str(tmp_path / "r")]) == 0
    md = (tmp_path / "r" / "report.md").read_text()
    for heading in ("## Where the cycles go", "## Bandwidth per memory", "## Costliest draw calls"):
        assert heading in md
    rows = [line for line in md.splitlines() if line.startswith("| 0 |")]
    assert len(rows) == 10 and all("begin" in r or "draw" in r for r in rows)
    cycles = [int(r.split("|")[4]) for r in rows]
    assert cycles == sorted(cycles, reverse=True)
    assert len(list((tmp_path / "r").glob("figure-*.png"))) == 2


def test_timeline_reads_every_state_the_schema_lists(runs):
    doc = json.loads((runs / "vgx" / "stats.json").read_text())
    kinds, states = unit_states(doc["schema"])
    assert states == ["busy", "stalled", "starved", "idle"] and "span_processor" in kinds and "host" in kinds
    schema = {**doc["schema"], "geometry_engine.waiting_cycles": {"unit": "cycles", "desc": "a fifth state"}}
    assert unit_states(schema)[1] == ["busy", "stalled", "starved", "idle", "waiting"]
    segs = segments(doc)
    assert sum(s["timing.ticks"] for _, s in segs) == doc["totals"]["timing.ticks"]


def test_a_sweep_of_two_traces_on_two_configs_is_keyed_by_content(tmp_path):
    for name in ("antialias", "motion_blur"):
        for ext in (".jsonl", ".npz"):
            if (ROOT / "traces" / "captured" / f"{name}{ext}").exists():
                shutil.copy(ROOT / "traces" / "captured" / f"{name}{ext}", tmp_path)
    configs = [str(ROOT / "configs" / c) for c in ("vgx.toml", "vgx-base.toml")]
    spec = tmp_path / "s.toml"
    spec.write_text(f'configs = {json.dumps(configs)}\n[grid]\ntrace = ["antialias.jsonl", "motion_blur.jsonl"]\n')
    sweep = load_sweep(spec)
    assert len(sweep.points) == 4 and {p.technique for p in sweep.points} == {"trace"}
    (tmp_path / "sub").mkdir()
    shutil.copy(tmp_path / "antialias.jsonl", tmp_path / "sub" / "moved.jsonl")
    spec2 = tmp_path / "s2.toml"
    spec2.write_text(f'configs = {json.dumps(configs)}\ntrace = "sub/moved.jsonl"\n')
    assert {p.key for p in load_sweep(spec2).points} == {p.key for p in sweep.points
                                                        if p.options["trace"] == "antialias.jsonl"}
    summary = run_sweep(sweep, tmp_path / "out", workers=1, progress=False)
    assert not summary.failed and summary.computed == 4
    assert main(["report", str(tmp_path / "out"), "-o", str(tmp_path / "r")]) == 0
    md = (tmp_path / "r" / "report.md").read_text()
    assert md.count("## Where the cycles go: point") == 4 and "## Bandwidth per memory, per point" in md


@pytest.mark.parametrize("text, message", [
    ('trace = "missing.jsonl"\n', r"trace \(missing\.jsonl\): .*no such trace file"),
    ('trace = "a.jsonl"\ntechnique = "antialias"\n', "either a technique"),
    ('trace = "a.jsonl"\n[options]\nsamples = 4\n', "no generator options"),
])
def test_bad_sweeps_of_traces_are_one_line(tmp_path, text, message):
    (tmp_path / "a.jsonl").write_text(TRACE.read_text())
    spec = tmp_path / "s.toml"
    spec.write_text(f'configs = ["{ROOT / "configs" / "vgx.toml"}"]\n' + text)
    with pytest.raises(SweepError, match=message):
        load_sweep(spec)


def test_run_prints_one_precision_notice_for_weights_below_one(runs, tmp_path, capsys):
    main(["run", str(ROOT / "configs" / "vgx.toml"), str(TRACE), "-o", str(tmp_path / "a")])
    out = capsys.readouterr().out
    assert out.count("notice") == 1 and "8 accumulation ops at weights below 1" in out and "128 of full white" in out
    main(["run", str(ROOT / "configs" / "vgx.toml"), str(ROOT / "traces" / "fig2-point-sampled.jsonl"), "-o",
          str(tmp_path / "b")])
    assert "notice" not in capsys.readouterr().out
