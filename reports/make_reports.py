"""Make the checked-in reports: python reports/make_reports.py [--only NAME ...] [--results DIR]

Imports the test captures (tests/capture/data/*.trace, made by tests/capture/make_captures.py) into
reports/captures/ (archsim import), runs every sweep of reports/sweeps/ (archsim sweep, resumable:
results under --results, default out/sweeps/) and writes its report into reports/<name>/
(index.html, report.md, the PNGs), writes the one-run reports of RUNS into reports/<name>/, then
the calibration of the configs against the paper's figures (reports/calibration.md). Rerunning
computes only what changed. The same by hand, for one sweep and one run:
    archsim sweep reports/sweeps/NAME.toml -o out/sweeps/NAME && archsim report out/sweeps/NAME -o reports/NAME
    archsim run CONFIG TRACE -o out/runs/NAME && archsim report out/runs/NAME -o reports/NAME
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CAPTURES = ("antialias", "depth_of_field", "lighting", "motion_blur")
RUNS = {"run-antialias-vgx": ("configs/vgx.toml", "traces/captured/antialias.jsonl")}  # name -> config, trace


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
    for spec in sorted((ROOT / "reports" / "sweeps").glob("*.toml")):
        if args.only is not None and spec.stem not in args.only:
            continue
        results = Path(args.results) / spec.stem
        summary = run_sweep(spec, results, progress=sys.stderr.isatty())
        if summary.failed:
            print(f"{spec.stem}: {len(summary.failed)} points failed (see {results}/points/*/error.txt)", file=sys.stderr)
            return 1
        out = report(results, ROOT / "reports" / spec.stem, references=lambda pt: reference_of(pt.technique, pt.options))
        print(f"{spec.stem}: {out / 'report.md'}")
    run_reports(Path(args.results).parent / "runs", args.only)
    if args.only is None:
        text = calibration.report()
        write_text(ROOT / "reports" / "calibration.md", text)
        print(f"calibration: {ROOT / 'reports' / 'calibration.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
