"""The timing model's accounts: busy and stalled cycles and traffic per segment, and the figures of stats.json.

Segments: a pass ends with each accumulation op that takes the colour buffer in (accumulate, load,
clear_accumulate, convolve); a frame ends with each swap. A segment's interval runs from the end of
the previous one to the cycle at which all the work issued so far is done (the pipeline drained and
the host idle). Busy and stalled cycles are attributed to the interval in which they happen (an item
straddling a boundary is split), so per segment busy + stalled + starved = the segment's cycles for
every unit, exactly. Traffic is the sum of the work records' bytes (records.Traffic) of the commands
consumed in the segment.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np

from archsim.core.records import MEMORIES, Traffic

# A draw call's row in stats.json (each frame's "draw_calls"): its trace line, the ticks of the common
# time base it added to the end of the work issued before it, the unit that was busiest with its items
# and that unit's busy cycles (of its own clock).
DRAW_COLUMNS = ("line", "ticks", "busiest_unit", "busiest_busy_cycles")


@dataclass
class Segment:
    kind: str  # "pass", "frame" (the rest of a frame after its passes) or "end" (after the last swap)
    line: int  # the trace line that ended it
    busy: np.ndarray
    stalled: np.ndarray
    end: int = 0  # model cycle at which it ended
    accum: int = 0  # cycles the accumulation ops added to the run's end
    traffic: np.ndarray = field(default_factory=lambda: np.zeros((len(MEMORIES), 2), np.int64))
    draws: list = field(default_factory=list)  # per draw call: (line, cycles added, busiest unit, its busy)


class Ledger:
    """The segments of a run and the open one, with the units' ticks and the traffic attributed to them."""

    def __init__(self, unit_names: tuple[str, ...], clock_khz: int, period: np.ndarray):
        self.unit_names, self.clock_khz, self.period = unit_names, clock_khz, period
        self.segments: list[Segment] = []
        self.open = self._new()

    def in_cycles(self, u: int, ticks: int) -> int | float:
        """Ticks of the common time base as cycles of unit u's own clock (an int when whole)."""
        whole, rest = divmod(int(ticks), int(self.period[u]))
        return whole if rest == 0 else ticks / int(self.period[u])

    def _new(self) -> Segment:
        U = len(self.unit_names)
        return Segment("end", 0, busy=np.zeros(U, np.int64), stalled=np.zeros(U, np.int64))

    def add_traffic(self, traffic: Traffic) -> None:
        self.open.traffic += traffic.bytes

    @property
    def last_end(self) -> int:
        return self.segments[-1].end if self.segments else 0

    def attribute(self, unit, S, F, L, busy=None, stalled=None) -> None:
        """Add busy [S, F) and stalled [F, L) cycles per unit to the segments whose intervals they fall in
        (busy, stalled: the per-unit sums over all the items, if the caller has them)."""
        U = len(self.unit_names)
        if unit.size == 0:
            return
        if busy is None:
            busy = np.bincount(unit, F - S, minlength=U).astype(np.int64)
            stalled = np.bincount(unit, L - F, minlength=U).astype(np.int64)
        ends = [s.end for s in self.segments]
        k0 = bisect_right(ends, int(S.min()))
        if k0 < len(ends):  # some items began before the last boundary: split those at the boundaries
            early = np.flatnonzero(S < ends[-1])
            unit, S, F, L = unit[early], S[early], F[early], L[early]
        done_b = np.zeros(U, np.int64)
        done_s = np.zeros(U, np.int64)
        for k in range(k0, len(self.segments)):
            b = ends[k]
            upto_b = np.bincount(unit, np.clip(b - S, 0, F - S), minlength=U).astype(np.int64)
            upto_s = np.bincount(unit, np.clip(b - F, 0, L - F), minlength=U).astype(np.int64)
            self.segments[k].busy += upto_b - done_b
            self.segments[k].stalled += upto_s - done_s
            done_b, done_s = upto_b, upto_s
        self.open.busy += busy[:U] - done_b
        self.open.stalled += stalled[:U] - done_s

    def close(self, kind: str, line: int, end: int) -> None:
        """End the open segment at cycle end (no earlier than the last one's end)."""
        seg = self.open
        seg.kind, seg.line, seg.end = kind, line, max(end, self.last_end)
        self.segments.append(seg)
        self.open = self._new()

    # ------------------------------------------------------------------------------------- figures
    def report(self) -> tuple[list[tuple[dict, list[dict], list]], dict]:
        """Per frame (its figures, its passes' figures, its draw calls' rows: DRAW_COLUMNS) and the whole
        run's figures."""
        frames, passes, start, frame_start, frame_segs = [], [], 0, 0, []
        for seg in self.segments:
            frame_segs.append(seg)
            if seg.kind == "pass":
                passes.append({"line": seg.line, "stats": self.figures([seg], start)})
            elif seg.kind == "frame":
                draws = [list(d) for s in frame_segs for d in s.draws]
                frames.append((self.figures(frame_segs, frame_start), passes, draws))
                passes, frame_start, frame_segs = [], seg.end, []
            start = seg.end
        return frames, self.figures(self.segments, 0)

    def figures(self, segs: list[Segment], start: int) -> dict:
        """Timing stats of consecutive segments taken together (a pass, a frame, the run): the interval
        in ticks of the common time base and in seconds, and per unit its states in its own cycles."""
        end = segs[-1].end if segs else start
        ticks = end - start
        U = len(self.unit_names)
        busy = sum((s.busy for s in segs), np.zeros(U, np.int64))
        stalled = sum((s.stalled for s in segs), np.zeros(U, np.int64))
        seconds = ticks / (self.clock_khz * 1e3)
        accum = sum(s.accum for s in segs)
        out = {"timing.ticks": int(ticks), "timing.seconds": seconds,
               "timing.accum_seconds": accum / (self.clock_khz * 1e3),
               "timing.accum_share": (accum / ticks) if ticks else 0.0}
        share = busy / ticks if ticks else np.zeros(U)
        top = int(np.argmax(share))
        out["timing.bottleneck"] = self.unit_names[top] if ticks else ""
        out["timing.bottleneck_busy_share"] = float(share[top]) if ticks else 0.0
        for u, name in enumerate(self.unit_names):
            out[f"{name}.busy_cycles"] = self.in_cycles(u, busy[u])
            out[f"{name}.stalled_cycles"] = self.in_cycles(u, stalled[u])
            out[f"{name}.starved_cycles"] = self.in_cycles(u, ticks - busy[u] - stalled[u])
            out[f"{name}.utilization"] = float(share[u])
        traffic = sum((s.traffic for s in segs), np.zeros((len(MEMORIES), 2), np.int64))
        for m, name in enumerate(MEMORIES):
            moved = int(traffic[m].sum())
            out[f"memory.{name}.bytes_moved"] = moved
            out[f"memory.{name}.bandwidth"] = moved / seconds if seconds else 0.0
        return out

    def schema(self) -> dict[str, dict[str, str]]:
        """Unit and description of every name figures() writes."""
        base = f"the common time base ({self.clock_khz / 1000:g} MHz, the least common multiple of the unit clocks)"
        out = {"timing.ticks": {"unit": "ticks", "desc": f"from the interval's start until its work is done, in "
                                f"ticks of {base}"},
               "timing.seconds": {"unit": "s", "desc": "modelled time of the interval"},
               "timing.accum_seconds": {"unit": "s", "desc": "time the accumulation ops added to the end of the "
                                        "work (each op: the end after it minus the end before it)"},
               "timing.accum_share": {"unit": "-", "desc": "accum_seconds / seconds"},
               "timing.bottleneck": {"unit": "-", "desc": "the unit busy for the largest share of the interval "
                                     "(the host included)"},
               "timing.bottleneck_busy_share": {"unit": "-", "desc": "the bottleneck's busy time / the interval"}}
        for u, name in enumerate(self.unit_names):
            clock = f"cycles of this unit's {self.clock_khz / int(self.period[u]) / 1000:g} MHz clock"
            out[f"{name}.busy_cycles"] = {"unit": "cycles", "desc": f"serving an item; {clock}"}
            out[f"{name}.stalled_cycles"] = {"unit": "cycles", "desc": "holding a finished item that the full FIFO "
                                             f"downstream would not take; {clock}"}
            out[f"{name}.starved_cycles"] = {"unit": "cycles", "desc": f"with no item to serve; {clock}"}
            out[f"{name}.utilization"] = {"unit": "-", "desc": "busy time / the interval"}
        for name in MEMORIES:
            out[f"memory.{name}.bytes_moved"] = {"unit": "bytes", "desc": "bytes read and written in the "
                                                 "interval"}
            out[f"memory.{name}.bandwidth"] = {"unit": "bytes/s", "desc": "bytes read and written per "
                                               "modelled second"}
        return out
