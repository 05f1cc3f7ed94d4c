"""The archsim command line.

    archsim run CONFIG TRACE -o DIR [--set section.key=value ...]
    archsim config CONFIG [--set ...]          print the fully resolved config
    archsim docs [--check]                     regenerate (or check) configs/README.md, traces/README.md
    archsim warmup [CONFIG ...]                compile every numba kernel ahead of time (once per install)
    archsim import CAPTURE.trace -o TRACE.jsonl [--frames A:B] [--strict]
                                               an apitrace capture of a GL 1.x program as a trace
    archsim generate TECHNIQUE [options] -o TRACE   write a trace of one of the paper's techniques
    archsim stats diff A B                     every figure that differs between two runs' stats, with B/A
    archsim sweep SWEEP.toml -o DIR [--scheduler ADDRESS] [--workers N] [--no-progress]
                                               run a grid of configs x technique options, resumable

Errors in the user's input are printed as one line, `archsim: error: ...`, with exit status 2 (the
command line's own errors too: `archsim: error: archsim run: ...`). SIGTERM is handled as Ctrl-C is:
whatever was staged is removed and the exit status is 130.
"""

from __future__ import annotations

import argparse
import signal
import sys
import textwrap
from pathlib import Path

from archsim import __version__
from archsim.core.errors import ArchsimError

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class Parser(argparse.ArgumentParser):
    """argparse with its errors as archsim's one line (argparse prints the usage, then the error)."""

    def error(self, message):
        print(f"archsim: error: {self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process is, so that it unwinds as Ctrl-C does."""


def _on_sigterm(signum, frame):
    raise Terminated()


def _add_set(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config field after the file and its presets, e.g. --set accum.bits=24; "
                        "the value is read as TOML (a bare word is a string); may be repeated")


COMMANDS = ("run", "config", "docs", "warmup", "generate", "import", "stats", "sweep", "report")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """archsim's parser; given the subcommand about to run (`command`), only the parsers it needs: the
    generate parser and the sweep parser's help import their modules (0.8 s), which `run` never uses."""
    p = Parser(
        prog="archsim",
        description="archsim: a cycle-level simulator of the SGI VGX framebuffer and its accumulation buffer "
                    "(Haeberli & Akeley, SIGGRAPH 1990). It runs command traces on a machine described by a "
                    "TOML config and writes the frames, the work of every unit and the memory traffic.")
    p.add_argument("--version", action="version", version=f"archsim {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    _add_run_commands(sub)
    if command in (None, "generate"):
        from archsim.generators.cli import add_parser as add_generate_parser

        add_generate_parser(sub)
    _add_workload_commands(sub, sweep_help=command in (None, "sweep"))
    return p


def _add_run_commands(sub) -> None:
    """run, config and docs."""
    r = sub.add_parser("run", help="run a trace on a machine config; write frames, stats and the resolved config",
                       description="Run TRACE on the machine described by CONFIG. Writes DIR/frame-NNNN.png for "
                                   "every swap, DIR/stats.json (work per unit, bytes per memory, per frame and in "
                                   "total), DIR/config.resolved.toml (every field as used) and prints a summary. "
                                   "Results are staged and moved into DIR only when the run succeeds.")
    r.add_argument("config", help="machine config (TOML), e.g. configs/vgx.toml")
    r.add_argument("trace", help="command trace (JSON Lines, format v1), e.g. traces/accum-demo.jsonl")
    r.add_argument("-o", "--out", required=True, metavar="DIR",
                   help="results folder: created, or replaced if it holds earlier archsim results")
    r.add_argument("--no-timing", action="store_true",
                   help="run the units' functional models only: the same frames and work records, no cycles "
                        "(faster; stats.json then has no timing figures)")
    _add_set(r)

    c = sub.add_parser("config", help="print the fully resolved config (after inherits, presets and --set)",
                       description="Resolve CONFIG as `run` would and print it as TOML, every field commented.")
    c.add_argument("config", help="machine config (TOML)")
    _add_set(c)

    d = sub.add_parser("docs", help="regenerate configs/README.md and traces/README.md from the code",
                       description="Write the config reference (configs/README.md) and the trace format "
                                   "reference (traces/README.md), generated from the declarations in the code.")
    d.add_argument("--root", default=".", help="project folder holding configs/ and traces/ (default: .)")
    d.add_argument("--check", action="store_true", help="only check that the files are up to date (exit 1 if not)")

    w = sub.add_parser("warmup", help="compile every numba kernel ahead of time (once per install; under two "
                                      "minutes on 2 cores), so that no run waits for a compile",
                       description="Compile every numba kernel build that runs, sweeps and reports use: the listed "
                                   "builds side by side, one process per core, then a small workload made for it on "
                                   "each machine config (the project's configs/ when present), which loads them and "
                                   "compiles any the list lacks; numba keeps them in its cache (__pycache__ beside "
                                   "the sources). Without it the first run compiles what it needs, on two cores, and "
                                   "says so. It byte-compiles "
                                   "archsim's modules too (for a Python told not to write bytecode). A second "
                                   "warmup takes seconds.")
    w.add_argument("configs", nargs="*", metavar="CONFIG",
                   help="machine configs to warm up for (default: configs/vgx.toml, vgx-base.toml, gl-mesa.toml, "
                        "reality-engine.toml)")


def _add_workload_commands(sub, sweep_help: bool = True) -> None:
    """import, stats, sweep (its description with the sweep file's format if sweep_help) and report."""
    im = sub.add_parser("import", help="an apitrace capture of an OpenGL 1.x program as an archsim trace",
                        description="Read CAPTURE (apitrace's binary format, snappy or gzip, versions 0 to 6) and "
                                    "write TRACE (JSON Lines and its .npz): the GL 1.x calls archsim models as trace "
                                    "commands, display lists expanded. Calls without effect on the image (queries, "
                                    "glFlush, glReadPixels, ...) are skipped; calls that would change it but are not "
                                    "modelled (fog, lines, buffer objects, texture units but 0, ...) are left out and listed "
                                    "with their counts and first call number. Nothing is written if the import fails.")
    im.add_argument("capture", metavar="CAPTURE.trace", help="an apitrace capture (apitrace trace -o CAPTURE.trace PROGRAM)")
    im.add_argument("-o", "--out", required=True, metavar="TRACE.jsonl", help="the trace to write (and TRACE.npz)")
    im.add_argument("--frames", default=None, metavar="A:B",
                    help="keep frames A to B-1 (from 0; a frame ends with a swap); earlier frames keep their state "
                         "changes but not their drawing; A or B may be left out")
    im.add_argument("--strict", action="store_true", help="refuse the capture at the first unmodelled call")

    st_ = sub.add_parser("stats", help="compare two runs' stats (archsim stats diff A B)",
                         description="archsim stats diff A B: every figure that differs between two runs' "
                                     "stats.json (files or the results folders holding them), with B/A.")
    st_sub = st_.add_subparsers(dest="stats_command", metavar="diff", required=True)
    sd = st_sub.add_parser("diff", help="every figure that differs between A and B, with the ratio B/A")
    sd.add_argument("a", metavar="A", help="stats.json, or a results folder holding one")
    sd.add_argument("b", metavar="B", help="stats.json, or a results folder holding one")

    if sweep_help:
        from archsim.analysis.sweep import help_text

        sweep_format = "\n\n" + help_text()
    else:
        sweep_format = ""
    s = sub.add_parser("sweep", help="run every point of a sweep (configs x overrides x technique options); "
                                     "resumable, on local processes or a Dask cluster",
                       description=textwrap.fill(
                           "Run every point of SWEEP.toml (a machine config with its overrides, and a "
                           "technique's trace generated with one set of options) and write each point's "
                           "frames, stats and result into DIR/points/<key>/. Points already finished in DIR "
                           "are not run again, so an interrupted sweep resumes where it stopped. A point that "
                           "fails is recorded in its error.txt; the others go on and the exit status is 1.",
                           100) + sweep_format,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("sweep", metavar="SWEEP.toml", help="the sweep file (format below), e.g. configs/sweeps/tiny.toml")
    s.add_argument("-o", "--out", required=True, metavar="DIR",
                   help="results folder: created, or resumed if it holds the results of an archsim sweep")
    s.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the points on the Dask distributed cluster of this scheduler, e.g. "
                        "tcp://10.0.0.1:8786 (needs dask[distributed]; archsim installed on the workers)")
    s.add_argument("--scheduler-timeout", type=float, default=5.0, metavar="SECONDS",
                   help="how long to wait for the Dask scheduler to answer before giving up (default: 5)")
    s.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local processes running points (default: the number of CPUs; not with --scheduler)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")

    rp = sub.add_parser("report", help="one HTML page (and a Markdown version) of a sweep's or a run's results, "
                                       "with plots",
                        description="On a run's folder (archsim run -o DIR): where the cycles go per pass and unit "
                                    "(a stacked timeline of each unit's states), the costliest draw calls with their "
                                    "trace lines, and bandwidth per memory. On a sweep's: read the results of "
                                    "`archsim sweep` in DIR (finished points only) and write "
                                    "OUT/index.html (self-contained: the plots are embedded), OUT/report.md and "
                                    "the plots as PNGs: frame time against samples by unit, architectures "
                                    "compared, error against samples with fitted slopes, speed against error "
                                    "(Pareto), utilization and bandwidth, image strips beside the reference and "
                                    "the error map, a table of every point, and each point as a run's report shows it; "
                                    "where the points antialias by several methods (raster.samples and passes: "
                                    "point sampling, multisample, accumulation, both), each method against "
                                    "effective samples, their Pareto fronts, where each wins, memory per pixel and "
                                    "bandwidth per frame. Several sweep folders: one page over all their points.")
    rp.add_argument("dir", metavar="DIR", nargs="+", help="a sweep's or a run's results folder (several: sweeps "
                                                          "reported on one page)")
    rp.add_argument("-o", "--out", default=None, metavar="OUT", help="report folder (default: DIR/report)")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv and argv[0] in COMMANDS else None)
    try:
        args, unknown = parser.parse_known_args(argv)
        if unknown and args.command != "generate":
            parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    except SystemExit as e:  # --help and --version exit 0, errors EXIT_USAGE
        return e.code if isinstance(e.code, int) else EXIT_USAGE
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    previous = signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (main() called from a thread): leave SIGTERM alone
        previous = None
    try:
        return _command(parser, args, unknown)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _command(parser, args, unknown) -> int:
    try:
        if args.command == "run":
            from archsim.tools.run import run

            summary = run(args.config, args.trace, args.out, args.overrides, timing=not args.no_timing)
            print(summary)
        elif args.command == "import":
            from archsim.capture.importer import import_capture, parse_frames

            summary = import_capture(args.capture, args.out, parse_frames(args.frames), args.strict)
            print("\n".join(summary.lines(args.capture, args.out)))
        elif args.command == "stats":
            from archsim.tools.stats import diff_text

            print(diff_text(args.a, args.b))
        elif args.command == "config":
            from archsim.core.config import load_config, to_toml

            cfg = load_config(args.config, args.overrides)
            sys.stdout.write(to_toml(cfg, f"resolved from {args.config}"))
        elif args.command == "generate":
            from archsim.generators.cli import run as generate, summary

            print(summary(generate(args, unknown), args.out))
        elif args.command == "sweep":
            from archsim.analysis.sweep import main as sweep

            return sweep(args)
        elif args.command == "report":
            from archsim.analysis.reference import reference_of
            from archsim.analysis.report import report

            one = args.dir[0]
            if not (Path(one) / "sweep.json").exists() and (Path(one) / "stats.json").exists():
                from archsim.analysis.run_report import run_report

                if len(args.dir) > 1:
                    from archsim.core.errors import ReportError

                    raise ReportError(f"{one}: a run's folder is reported alone (several folders: sweeps only)")
                out = run_report(one, args.out)
            else:
                out = report(args.dir if len(args.dir) > 1 else one, args.out,
                             references=lambda p: reference_of(p.technique, p.options))
            print(f"archsim report: {out / 'index.html'} and {out / 'report.md'}")
        elif args.command == "warmup":
            from archsim.tools.warmup import warmup

            warmup(args.configs or None, log=lambda line: print(line, flush=True))
        elif args.command == "docs":
            from archsim.tools.docs import write_docs

            stale = write_docs(Path(args.root), check=args.check)
            if args.check and stale:
                print("out of date: " + ", ".join(str(s) for s in stale) + " (run `archsim docs`)", file=sys.stderr)
                return 1
    except ArchsimError as e:
        print(f"archsim: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as e:
        what = "terminated" if isinstance(e, Terminated) else "interrupted"
        print(f"archsim: {what}; nothing was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def entry() -> None:
    """The `archsim` command (and python -m archsim): main, then a quick exit. The interpreter's own
    exit tears down every module and object, numba's and LLVM's among them (0.2 s of a 1.3 s run);
    here the exit handlers run and the output is flushed, and then the process ends."""
    from archsim.core import jit

    # a first run on an empty cache compiles on a second core too (kernel_builds.start_background);
    # warmup has its own pool, and main() driven in-process (the tests) compiles in its own process
    jit.compile_in_background(sys.argv[1:2] != ["warmup"])
    status = main()
    import atexit
    import os

    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said
            pass
    os._exit(status)


if __name__ == "__main__":
    entry()
