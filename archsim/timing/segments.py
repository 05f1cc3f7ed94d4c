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

from dataclasses import dataclass, field

import numpy as np

from archsim.core.jit import helper, kernel
from archsim.core.records import MEMORIES, Traffic
from archsim.timing.network import AccountRows

# A draw call's row in stats.json (each frame's "draw_calls"): its trace line, the ticks of the common
# time base it added to the end of the work issued before it, the unit that was busiest with its items
# and that unit's busy cycles (of its own clock).
DRAW_COLUMNS = ("line", "ticks", "busiest_unit", "busiest_busy_cycles")


@dataclass
class Segment(AccountRows):
    kind: str  # "pass", "frame" (the rest of a frame after its passes) or "end" (after the last swap)
    line: int  # the trace line that ended it
    acc: np.ndarray  # (3, units): the busy, stalled and idle ticks of each unit (AccountRows)
    end: int = 0  # model tick at which it ended
    accum: int = 0  # cycles the accumulation ops added to the run's end
    traffic: np.ndarray = field(default_factory=lambda: np.zeros((len(MEMORIES), 2), np.int64))
    # the draw calls' rows, a run of them a chunk: (their lines, the ticks each added, each one's busiest
    # unit and that unit's busy ticks: arrays), made into DRAW_COLUMNS' rows by the report
    draws: list = field(default_factory=list)


@helper
def _first_after(ends, a):
    """The first index k of the nondecreasing ends with ends[k] > a (np.searchsorted's side "right",
    written out: a kernel calling numpy's took 0.3 s more to load from the cache, a small run's time)."""
    lo, hi = 0, ends.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if ends[mid] > a:
            hi = mid
        else:
            lo = mid + 1
    return lo


@kernel
def _pieces(ends, early, open_acc):
    """The early items' busy, stalled and idle intervals (Ledger.attribute's rows) that lie in the
    segments before the open one, moved out of the open segment's accounts (open_acc, (3, U), less
    them): the segments' ends given (nondecreasing), segment k holding [ends[k - 1], ends[k]) (k = 0:
    all before ends[0]); what lies after the last end stays in the open one. Returns (k0, pieces):
    pieces (K - k0, 3, U) the ticks per unit in segments k0, k0 + 1, ... (k0: the first segment an
    early item's gap start lies in; an item's gap start is its first tick)."""
    K, U, n = ends.shape[0], open_acc.shape[1], early.shape[0]
    # each row's first segment, that of its gap start (its first tick; its later intervals lie at or after
    # it): one search a row
    seg_of = np.empty(n, np.int64)
    k0 = K
    for i in range(n):
        seg_of[i] = _first_after(ends, early[i, 1])
        k0 = min(k0, seg_of[i])
    out = np.zeros((K - k0, 3, U), np.int64)
    for i in range(n):
        u = early[i, 0]
        for state in range(3):
            first = 3 + state if state < 2 else 1  # busy: columns 3 to 4, stalled 4 to 5, idle 1 to 2
            a = early[i, first]
            b = early[i, first + 1]
            k = seg_of[i]
            while k < K and ends[k] <= a:  # the segment a lies in
                k += 1
            while k < K and a < b:
                cut = min(b, ends[k])
                out[k - k0, state, u] += cut - a
                open_acc[state, u] -= cut - a
                a = cut
                k += 1
    return k0, out


class Ledger:
    """The segments of a run and the open one, with the units' ticks and the traffic attributed to them."""

    def __init__(self, unit_names: tuple[str, ...], clock_khz: int, period: np.ndarray):
        self.unit_names, self.clock_khz, self.period = unit_names, clock_khz, period
        # figures' names, made once (a run's report writes them for every pass: Figure 11's 66 took 12 ms)
        U = len(unit_names)
        self._unit_keys = [f"{name}.{state}" for name in unit_names for state in
                           ("busy_cycles", "stalled_cycles", "starved_cycles", "idle_cycles", "utilization")]
        self._memory_names = [(f"memory.{name}.bytes_moved", f"memory.{name}.bandwidth") for name in MEMORIES]
        self._all_units4 = np.tile(np.arange(U), 4)
        self.segments: list[Segment] = []
        self._end_ticks = np.zeros(0, np.int64)  # the segments' ends
        self.open = self._new()

    def in_cycles(self, u: int, ticks: int) -> int | float:
        """Ticks of the common time base as cycles of unit u's own clock (an int when whole)."""
        whole, rest = divmod(int(ticks), int(self.period[u]))
        return whole if rest == 0 else ticks / int(self.period[u])

    def many_in_cycles(self, units: np.ndarray, ticks: np.ndarray) -> np.ndarray:
        """in_cycles(units[i], ticks[i]) for every i at once, as an object array of Python ints and floats.
        The float quotients are in_cycles' own: ticks below 2**53 are exact in float64, and one division
        rounds as Python's int / int does (past that, which MAX_TICKS allows, in_cycles itself)."""
        if len(ticks) and int(np.max(np.abs(ticks))) >= 1 << 53:
            out = np.empty(len(ticks), object)
            out[:] = [self.in_cycles(u, t) for u, t in zip(np.asarray(units).tolist(), np.asarray(ticks).tolist())]
            return out
        period = self.period[units]
        whole, rest = np.divmod(ticks, period)
        out = (ticks / period).astype(object)  # (Python floats; the whole quotients become Python ints)
        exact = rest == 0
        out[exact] = whole[exact].astype(object)
        return out

    def _new(self) -> Segment:
        U = len(self.unit_names)
        return Segment("end", 0, acc=np.zeros((3, U), np.int64))

    def add_traffic(self, traffic: Traffic) -> None:
        self.open.traffic += traffic.bytes

    @property
    def last_end(self) -> int:
        return self.segments[-1].end if self.segments else 0

    def attribute(self, acc, early) -> None:
        """Add a chunk's busy, stalled and idle ticks per unit (acc (3, U), its items' sums: chunks.Step)
        to the segments whose intervals they fall in: the open one, but for the parts before the last
        end of the early items' intervals (Step.early's rows, every item whose gap begins before the last
        end: unit, gap start, end of the gap's idle part, start, finish, leave; idle is [gap start, its
        end), busy [start, finish), stalled [finish, leave)), which go to the segments they lie in."""
        self.open.acc += acc
        if len(early) and len(self._end_ticks):  # (else, as for most chunks, every tick is the open segment's)
            k0, pieces = _pieces(self._end_ticks, early, self.open.acc)
            for seg, piece in zip(self.segments[k0:], pieces):
                seg.acc += piece

    def idle_tails(self, last_leave: np.ndarray, end: int) -> None:
        """Every unit idle from its last item's leave to the end of the run (nothing left to do)."""
        U = len(self.unit_names)
        tail_end = np.maximum(last_leave, end)
        rows = np.zeros((U, 6), np.int64)
        rows[:, 0], rows[:, 1] = np.arange(U), last_leave
        rows[:, 2:] = tail_end[:, None]  # the idle tail; no busy or stalled ticks
        acc = np.zeros((3, U), np.int64)
        acc[2] = tail_end - last_leave
        self.attribute(acc, rows)

    def close(self, kind: str, line: int, end: int) -> None:
        """End the open segment at cycle end (no earlier than the last one's end)."""
        seg = self.open
        seg.kind, seg.line, seg.end = kind, line, max(end, self.last_end)
        self.segments.append(seg)
        self._end_ticks = np.append(self._end_ticks, seg.end)
        self.open = self._new()

    # ------------------------------------------------------------------------------------- figures
    def report(self) -> tuple[list[tuple[dict, list[dict], list]], dict]:
        """Per frame (its figures, its passes' figures, its draw calls' rows: DRAW_COLUMNS) and the whole
        run's figures."""
        intervals, frame_of, start, frame_start, frame_segs = [], [], 0, 0, []  # figures' intervals, in order
        for seg in self.segments:
            frame_segs.append(seg)
            if seg.kind == "pass":
                intervals.append(([seg], start))
            elif seg.kind == "frame":
                intervals.append((frame_segs, frame_start))
                frame_of.append(len(intervals) - 1)
                frame_start, frame_segs = seg.end, []
            start = seg.end
        intervals.append((self.segments, 0))
        figures = self.figures(intervals)
        frames, first = [], 0
        for k in frame_of:  # a frame's passes are the intervals before it
            segs = intervals[k][0]
            passes = [{"line": intervals[i][0][0].line, "stats": figures[i]} for i in range(first, k)]
            frames.append((figures[k], passes, self._draw_rows([run for s in segs for run in s.draws])))
            first = k + 1
        return frames, figures[-1]

    def _draw_rows(self, runs: list[tuple]) -> list[list]:
        """Segment.draws' runs as DRAW_COLUMNS' rows, the busy ticks in the busiest unit's cycles (one
        conversion for a frame's calls)."""
        if not runs:
            return []
        lines = [line for run in runs for line in run[0]]
        ticks, top, busy = (np.concatenate([run[k] for run in runs]) for k in (1, 2, 3))
        names = self.unit_names
        return [list(row) for row in zip(lines, ticks.tolist(), [names[u] for u in top.tolist()],
                                         self.many_in_cycles(top, busy).tolist())]

    def figures(self, intervals: list[tuple[list[Segment], int]]) -> list[dict]:
        """Timing stats of each interval of consecutive segments taken together (a pass, a frame, the
        run; (its segments, its start tick)): the interval in ticks of the common time base and in
        seconds, and per unit its states in its own cycles. The units' figures of every interval are
        made in one conversion (in_cycles' values, each element on its own; Figure 11's report writes
        them for 68 intervals), with no Python loop over the units."""
        U, P = len(self.unit_names), len(intervals)
        ticks = [(segs[-1].end if segs else start) - start for segs, start in intervals]
        # a pass: its own arrays (read only)
        acc = np.stack([segs[0].acc if len(segs) == 1 else sum((s.acc for s in segs), np.zeros((3, U), np.int64))
                        for segs, _ in intervals])
        busy, stalled, idle = acc[:, 0], acc[:, 1], acc[:, 2]
        span = np.array(ticks, np.int64)[:, None]
        share = np.zeros((P, U))
        some = span[:, 0] > 0
        share[some] = busy[some] / span[some]
        top = np.argmax(share, axis=1).tolist()
        states = self.many_in_cycles(np.tile(self._all_units4, P), np.concatenate(
            [busy, stalled, span - busy - stalled - idle, idle], axis=1).ravel()).reshape(P, 4, U)
        table = np.empty((P, U, 5), object)  # a row a unit, as stats.json lists them
        table[:, :, :4] = states.transpose(0, 2, 1)
        table[:, :, 4] = share.astype(object)
        rows = table.reshape(P, 5 * U).tolist()
        out = []
        for k, (segs, _) in enumerate(intervals):
            t = ticks[k]
            seconds = t / (self.clock_khz * 1e3)
            accum = sum(s.accum for s in segs)
            f = {"timing.ticks": int(t), "timing.seconds": seconds,
                 "timing.accum_seconds": accum / (self.clock_khz * 1e3),
                 "timing.accum_share": (accum / t) if t else 0.0,
                 "timing.bottleneck": self.unit_names[top[k]] if t else "",
                 "timing.bottleneck_busy_share": float(share[k, top[k]]) if t else 0.0}
            f.update(zip(self._unit_keys, rows[k]))
            traffic = segs[0].traffic if len(segs) == 1 else sum((s.traffic for s in segs),
                                                                 np.zeros((len(MEMORIES), 2), np.int64))
            for (moved_name, bandwidth_name), moved in zip(self._memory_names, traffic.sum(axis=1).tolist()):
                f[moved_name] = moved
                f[bandwidth_name] = moved / seconds if seconds else 0.0
            out.append(f)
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
