"""The timing model's accounts: busy and stalled cycles and traffic per segment, and the figures of stats.json.

Segments: a pass ends with each accumulation op that takes the colour buffer in (accumulate, load,
clear_accumulate, convolve); a frame ends with each swap. A segment's interval runs from the end of
the previous one to the cycle at which all the work issued so far is done (the pipeline drained and
the host idle). Busy and stalled cycles are attributed to the interval in which they happen (an item
straddling a boundary is split), so per segment busy + stalled + starved + idle = the segment's
ticks for every unit, exactly. A unit is idle when it has nothing to do: its next item has not left
the host yet (the host is busy or waiting for a drain, or the trace is over), and starved when its
next item is on its way but has not reached it (a slower unit upstream). Traffic is the sum of the work records' bytes (records.Traffic) of the commands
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
    busy: np.ndarray  # (units,) ticks of each state
    stalled: np.ndarray
    idle: np.ndarray
    end: int = 0  # model tick at which it ended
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
        return Segment("end", 0, busy=np.zeros(U, np.int64), stalled=np.zeros(U, np.int64), idle=np.zeros(U, np.int64))

    def add_traffic(self, traffic: Traffic) -> None:
        self.open.traffic += traffic.bytes

    @property
    def last_end(self) -> int:
        return self.segments[-1].end if self.segments else 0

    def attribute(self, unit, S, F, L, busy=None, stalled=None, gap=None, issued=None, idle=None) -> None:
        """Add each item's busy [S, F) and stalled [F, L) ticks, and, given the leave of its unit's
        previous item (gap) and its issue time (issued: when its root left the host), the idle part of
        the gap before it, [gap, min(issued, S)), to the segments whose intervals they fall in (busy,
        stalled, idle: the per-unit sums over all the items, if the caller has them)."""
        if unit.size == 0:
            return
        self._spread("busy", unit, S, F, busy)
        self._spread("stalled", unit, F, L, stalled)
        if gap is not None:
            # the intervals' ends are needed only for the sums or to split them at a segment's end
            split = int(gap.min()) < self.last_end
            hi = np.maximum(gap, np.minimum(issued, S)) if idle is None or split else None
            self._spread("idle", unit, gap, hi, idle)

    def idle_tails(self, last_leave: np.ndarray, end: int) -> None:
        """Every unit idle from its last item's leave to the end of the run (nothing left to do)."""
        units = np.arange(len(self.unit_names))
        self._spread("idle", units, last_leave, np.maximum(last_leave, end))

    def _spread(self, state: str, unit, lo, hi, total=None) -> None:
        """Add the ticks [lo, hi) of each item's unit to the segments' `state`, split at the segments'
        ends (an interval that began before the last end is cut there); total: their sums per unit, if
        known (hi is then read only for intervals that began before the last end)."""
        U = len(self.unit_names)
        if total is None:
            total = np.bincount(unit, hi - lo, minlength=U).astype(np.int64)
        ends = [s.end for s in self.segments]
        k0 = bisect_right(ends, int(lo.min()))
        done = np.zeros(U, np.int64)
        if k0 < len(ends):  # some intervals began before the last boundary: split those at the boundaries
            early = np.flatnonzero(lo < ends[-1])
            u, a, b = unit[early], lo[early], hi[early]
            for k in range(k0, len(self.segments)):
                upto = np.bincount(u, np.clip(ends[k] - a, 0, b - a), minlength=U).astype(np.int64)
                getattr(self.segments[k], state)[:] += upto - done
                done = upto
        getattr(self.open, state)[:] += total[:U] - done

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
        idle = sum((s.idle for s in segs), np.zeros(U, np.int64))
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
            out[f"{name}.starved_cycles"] = self.in_cycles(u, ticks - busy[u] - stalled[u] - idle[u])
            out[f"{name}.idle_cycles"] = self.in_cycles(u, idle[u])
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
            out[f"{name}.starved_cycles"] = {"unit": "cycles", "desc": "with no item to serve while its next item "
                                             f"is on its way down the pipeline (a slower unit upstream); {clock}"}
            out[f"{name}.idle_cycles"] = {"unit": "cycles", "desc": "with nothing to do: its next item not yet sent "
                                          f"by the host (the host busy or waiting, or the work done); {clock}"}
            out[f"{name}.utilization"] = {"unit": "-", "desc": "busy time / the interval"}
        for name in MEMORIES:
            out[f"memory.{name}.bytes_moved"] = {"unit": "bytes", "desc": "bytes read and written in the "
                                                 "interval"}
            out[f"memory.{name}.bandwidth"] = {"unit": "bytes/s", "desc": "bytes read and written per "
                                               "modelled second"}
        return out
