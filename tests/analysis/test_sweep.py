"""`archsim sweep`: the sweep file and its errors, point keys, results, resume, failures, and Dask.

The tiny sweep is configs/sweeps/tiny.toml: antialias, polygons at 32x32, samples [1, 4] x patterns
[regular, jittered] on the VGX (4 points). Workers are wrapped (module-level functions, so that they
pickle into the pool's processes) to count which points each run computes.
"""

import functools
import json
import shutil
from pathlib import Path

import pytest

from archsim.analysis import sweep as S
from archsim.analysis.sweep import SweepInterrupted, evaluate, load_sweep, point_key, run_point, run_sweep
from archsim.tools.cli import main
from archsim.core.outputs import read_png

ROOT = Path(__file__).resolve().parents[2]
VGX = ROOT / "configs" / "vgx.toml"
TINY = ROOT / "configs" / "sweeps" / "tiny.toml"


# ----------------------------------------------------------------------------------- helpers


def _counting_worker(log, point):
    """run_point, after noting the point's key in the log (one line per point computed)."""
    with open(log, "a") as f:
        f.write(point.key + "\n")
    return run_point(point)


def _interrupting_worker(log, limit, point):
    """Computes `limit` points, then behaves as if Ctrl-C hit the sweep."""
    if len(_computed(log)) >= limit:
        raise KeyboardInterrupt
    return _counting_worker(log, point)


def _computed(log) -> list[str]:
    log = Path(log)
    return log.read_text().split() if log.exists() else []


def write_sweep(folder: Path, body: str, config: Path = VGX, name="s.toml") -> Path:
    """A sweep file in folder whose configs entry is a copy of `config` beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / "m.toml").exists():
        shutil.copy(config, folder / "m.toml")
    path = folder / name
    path.write_text(body)
    return path


BASE = """name = "t"
configs = ["m.toml"]
technique = "antialias"

[options]
scene = "polygons"
size = 16
"""


def files_of(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted((out / "points").rglob("*")) if p.is_file()}


def results_of(out: Path) -> dict[str, dict]:
    return {p.parent.name: json.loads(p.read_text()) for p in (out / "points").glob("*/result.json")}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The tiny sweep run once on local processes (shared by the tests that only read it)."""
    out = tmp_path_factory.mktemp("tiny") / "out"
    assert main(["sweep", str(TINY), "-o", str(out), "--workers", "2", "--no-progress"]) == 0
    return out


# ----------------------------------------------------------------------------------- the sweep file


@pytest.mark.parametrize("body, where, what", [
    (BASE + "[grid\nsamples = [1]\n", ":8", "not valid TOML"),
    (BASE.replace('technique = "antialias"', 'techniqe = "antialias"'), ":3: techniqe", "did you mean 'technique'"),
    (BASE.replace('"antialias"', '"antialis"'), ":3: technique", "did you mean 'antialias'"),
    (BASE.replace('["m.toml"]', '["missing.toml"]'), ":2: configs[0] (missing.toml)", "no such config file"),
    (BASE.replace('["m.toml"]', '"m.toml"'), ":2: configs", "expected a non-empty list of config paths"),
    (BASE + "[grid]\nsamples = 4\n", ":9: grid.samples", "expected a non-empty list"),
    (BASE + "[grid]\nsamples = []\n", ":9: grid.samples", "expected a non-empty list"),
    (BASE + "[grid]\nsampels = [1, 4]\n", ":9: grid.sampels", "did you mean 'samples'"),
    (BASE + "[grid]\nframes = [1, 4]\n", ":9: grid.frames", "does not apply to antialias (only to motion-blur)"),
    (BASE + "[grid]\nsamples = [1, 4.5]\n", ":9: grid.samples[1]", "samples must be an integer in 1..4096, got 4.5"),
    (BASE + "[grid]\nsamples = [1, \"4\"]\n", ":9: grid.samples[1]", "expected a number, not the string"),
    (BASE + "[grid]\npattern = [\"regular\", \"jitterd\"]\n", ":9: grid.pattern[1]", "did you mean 'jittered'"),
    (BASE + "[grid]\nsamples = [1, 4, 1]\n", ":9: grid.samples", "the value 1 is listed twice"),
    (BASE + "[grid]\nsize = [16, 24]\n", ":9: grid.size", "'size' is also in [options]"),
    (BASE + '[overrides]\n"accum.bitz" = [16]\n', ":9: overrides.accum.bitz", "did you mean 'bits'"),
    (BASE + '[overrides]\n"accum.bits" = [16, 17]\n', ":9: overrides.accum.bits", "expected one of 12, 16, 24, 32"),
    (BASE + '[overrides]\naccum.bits = [16, 17]\n', ":9: overrides.accum.bits", "expected one of 12, 16, 24, 32"),
    (BASE + '[overrides]\n"accum" = [16]\n', ":9: overrides.accum", "expected a config key \"section.key\""),
    (BASE + '[overrides]\n"accum.bits" = [12]\n"accum.colour_frac_bits" = [0, 4]\n', ":8: overrides",
     "config m.toml with --set accum.bits=12 --set accum.colour_frac_bits=4"),
    (BASE + "[grid]\nsamples = [1, 4]\n[[parts]]\nfilter = [\"box\"]\n[[parts]]\nfilter = [\"box\"]\n",
     ":12: parts[1]", "appears twice (both parts[0] and parts[1] give it)"),
    (BASE + "[grid]\nsamples = [1, 4]\n[[parts]]\nsamples = [16]\n", ":11: parts[0].samples", "also in [grid]"),
    (BASE + "[grid]\nsamples = [1, 4]\n[[exclude]]\nsamples = 16\n", ":10: exclude[0]", "matches no point"),
    (BASE + "[grid]\nsamples = [1, 4]\n[[exclude]]\nsample = 1\n", ":11: exclude[0].sample",
     "did you mean 'samples'"),
    (BASE + "[grid]\nsamples = [1]\n[[exclude]]\nsamples = 1\n", ": the sweep has no points", "excluded"),
])
def test_bad_sweep_file_is_one_line_naming_file_line_and_key(tmp_path, capsys, body, where, what):
    path = write_sweep(tmp_path, body)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "-o", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("archsim: error: ") and err.count("\n") == 1, err
    assert f"s.toml{where}" in err and what in err, err
    assert not out.exists()  # nothing runs, nothing is written


def test_missing_sweep_file_bad_workers_and_foreign_output_folder_are_one_line(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.toml"), "-o", str(tmp_path / "o")]) == 2
    assert "nope.toml: no such sweep file" in capsys.readouterr().err
    assert main(["sweep", str(TINY), "-o", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "--workers: expected a number of processes >= 1, got 0" in capsys.readouterr().err
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "thesis.tex").write_text("x")
    assert main(["sweep", str(TINY), "-o", str(tmp_path / "busy")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not empty and holds no archsim sweep" in err


def test_help_documents_the_sweep_file_format(capsys):
    assert main(["sweep", "--help"]) == 0
    text = capsys.readouterr().out
    for phrase in ("[overrides]", "[options]", "[grid]", "[[parts]]", "[[exclude]]", "--scheduler", "result.json",
                   "error.txt", "sha256"):
        assert phrase in text, phrase


def test_the_documented_example_and_the_shipped_sweeps_load(tmp_path):
    doc = S.__doc__
    block = doc[doc.index("A TOML file:") + len("A TOML file:"):doc.index("Generator options are")]
    example = "\n".join(line[4:] for line in block.splitlines())
    shutil.copy(VGX, tmp_path / "vgx.toml")
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "sweeps" / "example.toml").write_text(example)
    sweep = load_sweep(tmp_path / "sweeps" / "example.toml")
    # 2 bits x (4 samples x 2 filters x 2 patterns + 4 samples x importance) - 2 (relaxation at 1 sample)
    assert sweep.name == "aa-tiny" and len(sweep.points) == 2 * (4 * 2 * 2 + 4) - 2 * 2
    for path in sorted((ROOT / "configs" / "sweeps").glob("*.toml")):
        assert load_sweep(path).points, path


# ----------------------------------------------------------------------------------- points and keys


def test_grid_parts_and_exclude_expand_in_order(tmp_path):
    path = write_sweep(tmp_path, BASE + """
[overrides]
"accum.bits" = [16, 24]

[grid]
samples = [1, 4]

[[parts]]
filter = ["box", "gaussian"]
pattern = ["regular", "jittered"]

[[parts]]
filter = ["importance"]

[[exclude]]
filter = "gaussian"
samples = 1
"accum.bits" = [24]
""")
    sweep = load_sweep(path)
    got = [(p.overrides, p.options["samples"], p.options["filter"], p.options.get("pattern")) for p in sweep.points]
    want = [((f"accum.bits={b}",), s, f, pat)
            for b in (16, 24)
            for part in ([(f, pat) for f in ("box", "gaussian") for pat in ("regular", "jittered")],
                         [("importance", None)])
            for s in (1, 4) for f, pat in part
            if not (b == 24 and s == 1 and f == "gaussian")]
    assert got == want and len(got) == 2 * 2 * 5 - 2
    assert all(p.options["scene"] == "polygons" and p.options["size"] == 16 for p in sweep.points)
    assert len({p.key for p in sweep.points}) == len(sweep.points)
    # the overrides are in the machine that runs, and so in the key
    assert "bits = 24" in sweep.points[-1].config_toml and "bits = 16" in sweep.points[0].config_toml


def test_keys_are_stable_and_change_with_the_config_file_and_the_options(tmp_path):
    body = BASE + "[grid]\nsamples = [1, 4]\npattern = [\"regular\", \"jittered\"]\n"
    path = write_sweep(tmp_path, body)
    keys = [p.key for p in load_sweep(path).points]
    assert keys == [p.key for p in load_sweep(path).points]  # stable
    assert all(len(k) == 16 and int(k, 16) >= 0 for k in keys)
    p = load_sweep(path).points[0]
    # canonical: the order of the options and overrides does not matter, the version does
    assert point_key(p.config_toml, ["a.b=1", "c.d=2"], "antialias", {"x": 1, "y": 2}) == \
        point_key(p.config_toml, ["c.d=2", "a.b=1"], "antialias", {"y": 2, "x": 1})
    assert point_key(p.config_toml, p.overrides, p.technique, p.options) == p.key
    assert point_key(p.config_toml, p.overrides, p.technique, p.options, version="0.0.0") != p.key
    # a comment in the config file changes nothing; a value changes every point of that config
    config = tmp_path / "m.toml"
    config.write_text("# a new comment\n" + config.read_text())
    assert [p.key for p in load_sweep(path).points] == keys
    config.write_text(config.read_text().replace("span_processors = 10", "span_processors = 5"))
    assert not set(keys) & {p.key for p in load_sweep(path).points}
    config.write_text(config.read_text().replace("span_processors = 5", "span_processors = 10"))
    assert [p.key for p in load_sweep(path).points] == keys
    # an option changes the keys of its points only; a new grid value adds points, keeps the others
    path.write_text(body.replace("size = 16", "size = 24"))
    assert not set(keys) & {p.key for p in load_sweep(path).points}
    path.write_text(body.replace("samples = [1, 4]", "samples = [1, 4, 16]"))
    assert set(keys) < {p.key for p in load_sweep(path).points}
    path.write_text(body.replace('"regular", "jittered"', '"regular", "random"'))
    assert len(set(keys) & {p.key for p in load_sweep(path).points}) == 2


def test_run_point_is_pure_and_returns_the_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    point = load_sweep(TINY).points[3]
    outcome = run_point(point)
    assert list(tmp_path.iterdir()) == []  # wrote nothing where it ran
    names = [name for name, _ in outcome["files"]]
    assert names == ["frame-0000.png", "config.resolved.toml", "stats.txt", "stats.json"]
    assert outcome["files"][0][1].startswith(b"\x89PNG")
    r = outcome["result"]
    assert r["key"] == point.key and r["point"] == point.spec()
    # evaluate(): the frame against the polygons' float64 reference (archsim/analysis/reference.py)
    assert r["error"]["reference"]["method"] == "sampled" and 0 < r["error"]["rmse"] < 60
    assert r["trace"]["meta"]["samples"] == 4 and r["trace"]["meta"]["pattern"] == "jittered"
    assert evaluate(point, []) is None  # the metrics hook: nothing yet


# ----------------------------------------------------------------------------------- running


def test_tiny_sweep_writes_every_point_as_archsim_run_would(tiny_run, tmp_path):
    sweep = load_sweep(TINY)
    spec = json.loads((tiny_run / "sweep.json").read_text())
    assert spec["name"] == "tiny" and [p["key"] for p in spec["points"]] == [p.key for p in sweep.points]
    assert spec["points"][0]["options"] == {"scene": "polygons", "size": 32, "samples": 1, "pattern": "regular"}
    results = results_of(tiny_run)
    assert sorted(results) == sorted(p.key for p in sweep.points)
    for point in sweep.points:
        folder = tiny_run / "points" / point.key
        assert sorted(f.name for f in folder.iterdir()) == ["config.resolved.toml", "frame-0000.png", "result.json",
                                                            "stats.json", "stats.txt"]
        r = results[point.key]
        assert set(r) == {"key", "point", "trace", "frames", "timing", "totals", "error"}
        assert r["point"] == point.spec() and r["frames"] == ["frame-0000.png"] and r["error"]["rmse"] > 0
        stats = json.loads((folder / "stats.json").read_text())
        assert stats["totals"] == {**r["totals"], **r["timing"]}
        assert r["timing"]["timing.ticks"] > 0 and "timing.bottleneck" in r["timing"]
        assert r["totals"]["accumulation_buffer.accumulate_ops"] == point.options["samples"]
    # one point against `archsim generate` + `archsim run` of the same trace: the same frame and stats
    point = sweep.points[3]
    trace = tmp_path / "t.jsonl"
    assert main(["generate", "antialias", "--scene", "polygons", "--size", "32", "--samples", "4",
                 "--pattern", "jittered", "-o", str(trace)]) == 0
    assert main(["run", str(VGX), str(trace), "-o", str(tmp_path / "run")]) == 0
    folder = tiny_run / "points" / point.key
    assert (read_png(tmp_path / "run" / "frame-0000.png") == read_png(folder / "frame-0000.png")).all()
    ran = json.loads((tmp_path / "run" / "stats.json").read_text())
    swept = json.loads((folder / "stats.json").read_text())
    assert ran["totals"] == swept["totals"] and ran["frames"] == swept["frames"]


def test_resume_recomputes_exactly_the_missing_point(tiny_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(tiny_run, out)
    log = tmp_path / "log"
    worker = functools.partial(_counting_worker, str(log))
    keys = [p.key for p in load_sweep(TINY).points]
    before = files_of(out)
    stamps = {k: (out / "points" / k / "result.json").stat().st_mtime_ns for k in keys}
    summary = run_sweep(TINY, out, workers=2, progress=False, worker=worker)
    assert _computed(log) == [] and (summary.computed, summary.done_before) == (0, 4)
    missing = keys[2]
    (out / "points" / missing / "result.json").unlink()
    summary = run_sweep(TINY, out, workers=2, progress=False, worker=worker)
    assert _computed(log) == [missing] and (summary.computed, summary.done_before) == (1, 3)
    assert files_of(out) == before  # recomputed bit for bit; nothing else lost or changed
    for k in keys:
        if k != missing:
            assert (out / "points" / k / "result.json").stat().st_mtime_ns == stamps[k]


def test_interrupted_sweep_keeps_finished_points_and_resumes(tiny_run, tmp_path):
    out = tmp_path / "out"
    log = tmp_path / "log"
    keys = [p.key for p in load_sweep(TINY).points]
    with pytest.raises(SweepInterrupted) as info:
        run_sweep(TINY, out, workers=1, progress=False, worker=functools.partial(_interrupting_worker, str(log), 2))
    assert info.value.summary.done == 2
    assert _computed(log) == keys[:2]
    assert sorted(results_of(out)) == sorted(keys[:2])
    # killed while writing a point: its folder holds a frame but no result.json, so it is redone
    half = out / "points" / keys[3]
    half.mkdir()
    (half / "frame-0000.png").write_bytes(b"truncated")
    stamps = {k: (out / "points" / k / "result.json").stat().st_mtime_ns for k in keys[:2]}
    summary = run_sweep(TINY, out, workers=2, progress=False, worker=functools.partial(_counting_worker, str(log)))
    assert sorted(_computed(log)) == sorted(keys) and (summary.computed, summary.done_before) == (2, 2)
    assert files_of(out) == files_of(tiny_run)  # the same results as a sweep never interrupted
    assert all((out / "points" / k / "result.json").stat().st_mtime_ns == stamps[k] for k in keys[:2])


def test_interrupt_on_the_command_line_says_how_many_points_are_done(tmp_path, capsys, monkeypatch):
    real = S.run_sweep

    def interrupted(*args, **kwargs):
        return real(*args, **kwargs, worker=functools.partial(_interrupting_worker, str(tmp_path / "log"), 1))

    monkeypatch.setattr(S, "run_sweep", interrupted)
    assert main(["sweep", str(TINY), "-o", str(tmp_path / "o"), "--workers", "1", "--no-progress"]) == 130
    err = capsys.readouterr().err
    assert err == (f"archsim: interrupted; 1 of 4 points done in {tmp_path / 'o'} "
                   f"(run the same command again to resume)\n")


def test_a_failing_point_is_recorded_and_the_others_go_on(tmp_path, capsys):
    # the generator refuses filter importance with a pattern other than gaussian: found when it runs
    path = write_sweep(tmp_path, BASE + "[grid]\nfilter = [\"box\", \"importance\"]\npattern = [\"regular\"]\n")
    out = tmp_path / "out"
    assert main(["sweep", str(path), "-o", str(out), "--workers", "2", "--no-progress"]) == 1
    captured = capsys.readouterr()
    box, bad = load_sweep(path).points
    assert (out / "points" / box.key / "result.json").exists()
    assert not (out / "points" / bad.key / "result.json").exists()
    error = (out / "points" / bad.key / "error.txt").read_text()
    assert "filter 'importance' draws its samples from the Gaussian" in error
    assert captured.err.count("\n") == 1 and captured.err.startswith("archsim: error: sweep t: 1 of 2 points failed: "
                                                                      + bad.key)
    assert "1 failed" in captured.out
    # a re-run tries the failed point again, never the finished one
    log = tmp_path / "log"
    summary = run_sweep(path, out, workers=1, progress=False, worker=functools.partial(_counting_worker, str(log)))
    assert _computed(log) == [bad.key] and [k for k, _ in summary.failed] == [bad.key]


def test_scheduler_without_dask_is_one_line(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # import fails as if not installed
    assert main(["sweep", str(TINY), "-o", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs dask.distributed" in err


def test_dask_cluster_gives_the_same_results_bit_for_bit(tiny_run, tmp_path):
    distributed = pytest.importorskip("dask.distributed", reason="dask[distributed] is not installed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        out = tmp_path / "dask"
        assert main(["sweep", str(TINY), "-o", str(out), "--scheduler", cluster.scheduler_address,
                     "--no-progress"]) == 0
    local, remote = files_of(tiny_run), files_of(out)
    assert sorted(remote) == sorted(local) and len(remote) == 4 * 5
    for name in local:
        assert remote[name] == local[name], name  # PNG bytes, stats.json, result.json, resolved config
    assert json.loads((out / "sweep.json").read_text())["points"] == \
        json.loads((tiny_run / "sweep.json").read_text())["points"]
