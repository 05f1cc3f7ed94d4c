"""Make the checked-in reports: python reports/make_reports.py [--only NAME ...] [--results DIR]

Imports the test captures (tests/capture/data/*.trace, made by tests/capture/make_captures.py) into
reports/captures/ (archsim import), runs every sweep of reports/sweeps/ and of CONFIG_SWEEPS
(configs/sweeps/texture-antialiasing.toml, whose report opens with its own findings: mipmapping
against supersampling) (archsim sweep, resumable: results under --results, default out/sweeps/) and
writes its report into reports/<name>/
(index.html, report.md, the PNGs); a folder of sweeps, reports/sweeps/<name>/*.toml, is one report over
all of them (reports/multisample-vs-accumulation/: the methods on three scenes, each scene its own
sweep because each is its own technique; results under --results/<name>/<sweep>/). Then it writes
the one-run reports of RUNS into reports/<name>/, then
the calibration of the configs against the paper's figures (reports/calibration.md, with its size
study's plot), and, with --only sensitivity, the sensitivity study (reports/sensitivity/, about 15
minutes), and the precision study of the accumulation formats (reports/precision/, about 2 minutes;
--only precision makes it alone). The throughput reports end with the hardware-against-software headline and the range the
sensitivity study gives it. Rerunning computes only what changed. The same by hand, for one sweep and one run:
    archsim sweep reports/sweeps/NAME.toml -o out/sweeps/NAME && archsim report out/sweeps/NAME -o reports/NAME
    (a folder: archsim sweep reports/sweeps/NAME/A.toml -o out/sweeps/NAME/A, and B, ..., then
    archsim report out/sweeps/NAME/A out/sweeps/NAME/B ... -o reports/NAME)
    archsim run CONFIG TRACE -o out/runs/NAME && archsim report out/runs/NAME -o reports/NAME
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CAPTURES = ("antialias", "depth_of_field", "lighting", "motion_blur")
RUNS = {"run-antialias-vgx": ("configs/vgx.toml", "traces/captured/antialias.jsonl")}  # name -> config, trace
# sweeps kept beside the configs, each with its report's own findings: name -> (sweep file, lead blocks' module)
CONFIG_SWEEPS = {"texture-antialiasing": ("configs/sweeps/texture-antialiasing.toml", "archsim.analysis.texture_comparison")}


def import_captures() -> None:
    from archsim.capture.importer import import_capture

    for name in CAPTURES:
        import_capture(ROOT / "tests" / "capture" / "data" / f"{name}.trace", ROOT / "traces" / "captured" / f"{name}.jsonl")


def run_reports(results: Path, only) -> None:
    from archsim.analysis.run_report import run_report
    from archsim.tools.run import run

    for name, (config, trace) in RUNS.items():
        if only is None or name in only:
            run(config, trace, str(results / name))
            print(f"{name}: {run_report(results / name, ROOT / 'reports' / name) / 'report.md'}")


def headline(results: Path, report_md: Path) -> None:
    """Append to a throughput report how much the hardware accumulation buys at each pass count (the
    base VGX's frame time over the VGX's), with the range the sensitivity study finds for Figure 11."""
    import json

    from archsim.analysis.report import load
    from archsim.core.outputs import write_text

    _, points = load(results)
    by = {(Path(p.config).stem, p.samples): p.seconds for p in points}
    counts = sorted({s for _, s in by})
    ratios = [(s, by[("vgx-base", s)] / by[("vgx", s)]) for s in counts if ("vgx", s) in by and ("vgx-base", s) in by]
    if not ratios:
        return
    lines = ["", "## Hardware against software accumulation", "",
             "The base VGX's frame time over the VGX's (software accumulation on the host against the MultiBuffer's "
             "image engines): " + ", ".join(f"{r:.1f}x at {s} passes" for s, r in ratios) + "."]
    sens = ROOT / "reports" / "sensitivity" / "results.json"
    if sens.exists():
        doc = json.loads(sens.read_text())
        name = "hardware accumulation speed-up, Figure 11"
        values = [v[name] for fv in doc["moved"].values() for v in fv.values()]
        lines.append(f"Per pass on Figure 11 the sensitivity study (reports/sensitivity/) finds {doc['baseline'][name]:.1f}x, "
                     f"between {min(values):.1f}x and {max(values):.1f}x when any one timing estimate is halved or "
                     "doubled: the ratio rests on estimates, above all the host's clock and instruction counts.")
    write_text(report_md, report_md.read_text() + "\n".join(lines) + "\n")


def main(argv=None) -> int:
    from archsim.tools import calibration
    from archsim.analysis.reference import reference_of
    from archsim.analysis.report import report
    from archsim.analysis.sweep import run_sweep
    from archsim.core.outputs import write_text

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", nargs="*", default=None, help="sweep names to make (default: all, and the calibration)")
    p.add_argument("--results", default=str(ROOT / "out" / "sweeps"), help="where the sweeps' results go")
    args = p.parse_args(argv)
    import_captures()
    sweeps = ROOT / "reports" / "sweeps"
    specs = sorted([*sweeps.glob("*.toml"), *(d for d in sweeps.iterdir() if d.is_dir())])
    specs += [ROOT / path for path, _ in CONFIG_SWEEPS.values()]
    for spec in specs:
        if args.only is not None and spec.stem not in args.only:
            continue
        name = spec.stem if spec.is_file() else spec.name
        files = [spec] if spec.is_file() else sorted(spec.glob("*.toml"))
        folders = [Path(args.results) / name / (f.stem if spec.is_dir() else "") for f in files]
        for f, results in zip(files, folders):
            summary = run_sweep(f, results, progress=sys.stderr.isatty())
            if summary.failed:
                print(f"{f.stem}: {len(summary.failed)} points failed (see {results}/points/*/error.txt)", file=sys.stderr)
                return 1
        lead = importlib.import_module(CONFIG_SWEEPS[name][1]).lead_blocks if name in CONFIG_SWEEPS else None
        out = report(folders if spec.is_dir() else folders[0], ROOT / "reports" / name,
                     references=lambda pt: reference_of(pt.technique, pt.options), name=name if spec.is_dir() else None,
                     lead=lead)
        if name.startswith("throughput-"):
            headline(folders[0], out / "report.md")
        print(f"{name}: {out / 'report.md'}")
    run_reports(Path(args.results).parent / "runs", args.only)
    if args.only is None or "precision" in args.only:
        from archsim.analysis import precision

        print(f"precision: {precision.write(ROOT / 'reports' / 'precision') / 'report.md'}")
    if args.only is not None and "sensitivity" in args.only:
        from archsim.tools import sensitivity

        sensitivity.main(["-o", str(ROOT / "reports" / "sensitivity")])
    if args.only is None:
        text = calibration.report(ROOT / "reports" / "calibration-size.png")
        write_text(ROOT / "reports" / "calibration.md", text)
        print(f"calibration: {ROOT / 'reports' / 'calibration.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
