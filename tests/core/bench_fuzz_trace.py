"""The trace reader's fuzz at length (not a test: run by hand, its counts go in the notes):

    PYTHONPATH=. python tests/core/bench_fuzz_trace.py [EXAMPLES]     (default 20,000)

Runs the mutations of tests/core/test_fuzz_trace.py and counts the outcomes: traces read, traces
refused with a TraceError, and escapes (any other exception), by type; exit status 1 if any escaped.

Recorded (2-core machine, shared): 20000 examples (10436 inline traces, 9564 with an .npz) in 333 s:
1807 read, 18193 refused with a TraceError, 0 escapes. The same run against the reader before issue
17's fixes escaped 45 times in 1500 examples (zlib.error, BadZipFile, OverflowError, RecursionError,
OSError, EOFError).
"""

from __future__ import annotations

import collections
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from hypothesis import HealthCheck, given, settings  # noqa: E402

from archsim.core.trace import read_trace  # noqa: E402,F401 - imported first so the timing is the fuzz's
from test_fuzz_trace import mutated_trace, outcome  # noqa: E402


def main(examples: int) -> int:
    counts: collections.Counter = collections.Counter()
    escapes: dict[str, str] = {}

    @settings(max_examples=examples, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(mutated_trace())
    def run(example):
        o = outcome(example)
        counts["examples"] += 1
        counts["npz" if example[1] is not None else "inline"] += 1
        if isinstance(o, str):
            counts[o] += 1
        else:
            counts["escapes"] += 1
            escapes.setdefault(type(o).__name__, f"{o}"[:200])

    start = time.perf_counter()
    run()
    seconds = time.perf_counter() - start
    print(f"{counts['examples']} examples ({counts['inline']} inline traces, {counts['npz']} with an .npz) "
          f"in {seconds:.0f} s: {counts['read']} read, {counts['refused']} refused with a TraceError, "
          f"{counts['escapes']} escapes")
    for name, message in escapes.items():
        print(f"  {name}: {message}")
    return 1 if counts["escapes"] else 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 20_000))
