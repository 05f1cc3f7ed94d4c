"""Byte-identical results across a change: every shipped trace on every shipped config, hashed.

    python tests/golden.py save DIR       run them all and write DIR/golden.json
    python tests/golden.py compare DIR    run them all again and list every file that differs

For a change that must not change behaviour (a redesign, a speed-up): save on the commit before it,
compare on the commit after. Each run goes through `archsim run` in-process, so a run that fails
records its one-line error, which must stay the same too. Recorded per run: the SHA-256 of every
file written (each frame's PNG, stats.json, config.resolved.toml) and the summary printed. The
bad-input corpus's cases (tests/tools/corpus/cases.toml) are runs too, their exit status and error
line recorded word for word: a speed-up that moves arithmetic into a kernel can change which error
a bad trace gets, or its text, where every shipped trace still runs the same.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import shutil
import sys
import tempfile
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ("vgx", "vgx-base", "gt", "gl-mesa")
CORPUS = ROOT / "tests" / "tools" / "corpus"


def cases() -> list[tuple[str, str, tuple[str, ...]]]:
    """(name, config, extra arguments) for every run: each trace on each config with timing, and on
    vgx with the functional models only."""
    traces = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "traces").glob("*.jsonl"))
    out = [(f"{c}/{Path(t).stem}", f"configs/{c}.toml", (t,)) for t in traces for c in CONFIGS]
    out += [(f"vgx-no-timing/{Path(t).stem}", "configs/vgx.toml", (t, "--no-timing")) for t in traces]
    return out


def corpus_cases() -> list[tuple[str, list[str]]]:
    """(name, command line) for each corpus case that needs no file made first (the corpus test's
    makers), its placeholders filled but for {out} (run_command's)."""
    import tomllib

    cases = tomllib.loads((CORPUS / "cases.toml").read_text(encoding="utf-8"))["case"]
    subs = {"{corpus}": str(CORPUS), "{root}": str(ROOT), "{long}": "n" * 300}
    out = []
    for case in cases:
        if "make" in case or any("{tmp}" in a for a in case["args"]):
            continue
        args = list(case["args"])
        for k, v in subs.items():
            args = [a.replace(k, v) for a in args]
        out.append((f"corpus/{case['id']}", args))
    return out


def run_one(config: str, args: tuple[str, ...], scratch: Path) -> dict:
    return run_command(["run", config, args[0], "-o", "{out}", *args[1:]], scratch)


def run_command(argv: list[str], scratch: Path) -> dict:
    """archsim's command line in this process ({out} in argv: a fresh folder under scratch): its exit
    status, what it printed (paths as placeholders) and the SHA-256 of each file it wrote there."""
    from archsim.core import jit
    from archsim.tools.cli import main

    out_dir = scratch / "out"
    if out_dir.exists():
        shutil.rmtree(out_dir)
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main([a.replace("{out}", str(out_dir)) for a in argv])

    def placed(text: str) -> str:
        return text.replace(str(out_dir), "OUT").replace(str(CORPUS), "{corpus}").replace(str(ROOT), "{root}")

    # (numba's one-line notice of a first compile depends on what ran before in the process)
    err = "".join(line for line in stderr.getvalue().splitlines(keepends=True) if line.rstrip("\n") != jit.NOTICE)
    result = {"status": status, "stdout": placed(stdout.getvalue()), "stderr": placed(err)}
    if out_dir.is_dir():
        result["files"] = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(out_dir.iterdir())}
    return result


def run_all(only: str | None) -> dict:
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs = [(name, partial(run_one, config, args)) for name, config, args in cases()]
        runs += [(name, partial(run_command, argv)) for name, argv in corpus_cases()]
        for name, run in runs:
            if only and only not in name:
                continue
            results[name] = run(Path(tmp))
            print(f"{name}: {results[name]['status']}", file=sys.stderr, flush=True)
    return results


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("action", choices=("save", "compare"))
    p.add_argument("dir", type=Path)
    p.add_argument("--only", default=None, help="only the runs whose name contains this")
    a = p.parse_args()
    import os

    os.chdir(ROOT)
    results = run_all(a.only)
    if a.action == "save":
        a.dir.mkdir(parents=True, exist_ok=True)
        (a.dir / "golden.json").write_text(json.dumps(results, indent=1, sort_keys=True))
        print(f"saved {len(results)} runs to {a.dir / 'golden.json'}")
        return 0
    golden = json.loads((a.dir / "golden.json").read_text())
    differ = [name for name in results if results[name] != golden.get(name)]
    for name in differ:
        g, r = golden.get(name, {}), results[name]
        parts = [k for k in ("status", "stdout", "stderr") if g.get(k) != r.get(k)]
        gf, rf = g.get("files", {}), r.get("files", {})
        parts += [f for f in sorted(set(gf) | set(rf)) if gf.get(f) != rf.get(f)]
        print(f"DIFFERS {name}: {', '.join(parts)}")
    print(f"{len(results) - len(differ)} of {len(results)} runs identical")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
