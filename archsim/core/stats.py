"""Work records and stats.json.

Each unit counts its work in a WorkRecord: a dataclass of integer counters, each declared with a
unit and a one-line description (counter()). Stats are named hierarchically, `unit.counter` (e.g.
`accumulation_buffer.accumulate_pixels`), and stats.json carries every name's unit and description
beside the values, per frame and in total. The timing model (archsim/timing/) turns the units' work,
item by item, into cycles; its figures (cycles, busy, stalled and starved cycles per unit, bandwidth)
join the counters, per pass, per frame and in total, with their units and descriptions too; each
frame also has its draw calls as a table (`draw_calls`: columns and rows, timing/segments.py's
DRAW_COLUMNS), what each cost.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from dataclasses import dataclass

import numpy as np

from archsim.core.frozen import field_names, shallow_copy
from archsim.core.records import MEMORIES, NO_TRAFFIC, Traffic

STATS_FORMAT = "archsim-stats"
STATS_VERSION = 2


def counter(unit: str, doc: str):
    return dataclasses.field(default=0, metadata={"unit": unit, "doc": doc})


@functools.cache
def _keys(cls, prefix: str) -> tuple[tuple[str, str], ...]:
    """(counter, its stats name prefix.counter) for each counter of a work record class."""
    return tuple((name, f"{prefix}.{name}") for name in field_names(cls))


@dataclass
class WorkRecord:
    """Base of every unit's work record: integer counters that add up."""

    def add(self, other: WorkRecord) -> None:
        mine, theirs = self.__dict__, other.__dict__
        for name in field_names(type(self)):  # (add runs for every unit at every draw call)
            mine[name] += theirs[name]

    def copy(self):
        return shallow_copy(self)  # (the counters are ints: a shallow copy is a copy)

    @classmethod
    def schema(cls, prefix: str) -> dict[str, dict[str, str]]:
        return {f"{prefix}.{f.name}": {"unit": f.metadata["unit"], "desc": f.metadata["doc"]}
                for f in dataclasses.fields(cls)}

    def values(self, prefix: str) -> dict[str, int]:
        mine = self.__dict__
        return {key: int(mine[name]) for name, key in _keys(type(self), prefix)}

    def since(self, other: WorkRecord, prefix: str) -> dict[str, int]:
        """values() of the work done since other (a copy of this record made earlier)."""
        mine, theirs = self.__dict__, other.__dict__
        return {key: int(mine[name] - theirs[name]) for name, key in _keys(type(self), prefix)}


@dataclass
class BufferTraffic(WorkRecord):
    """Bytes moved between one framebuffer memory (colour, z, stencil, accumulation) and the engines."""

    bytes_read: int = counter("bytes", "bytes read from this memory")
    bytes_written: int = counter("bytes", "bytes written to this memory")


class MemoryTraffic:
    """The traffic counters of every framebuffer memory, shared by the memories that move the bytes
    (the framebuffer's colour, z and stencil, the accumulation buffer): the run's totals, per memory,
    and take(), the bytes moved since the last take, which the machine calls once per command to put
    the command's traffic into its work record."""

    def __init__(self):
        self.buffers = {name: BufferTraffic() for name in MEMORIES}
        self._at = {name: 2 * i for i, name in enumerate(MEMORIES)}  # a memory's place in _since
        # the bytes read and written per memory since the last take, flat in MEMORIES' order (Python
        # ints: a take builds one small array from them, where reading the totals back cost it 10 us)
        self._since = [0] * (2 * len(MEMORIES))
        self._moved = False  # any read, write or add since the last take (most commands make none)

    def read(self, memory: str, nbytes: int) -> None:
        n = int(nbytes)
        self.buffers[memory].bytes_read += n
        self._since[self._at[memory]] += n
        self._moved = True

    def write(self, memory: str, nbytes: int) -> None:
        n = int(nbytes)
        self.buffers[memory].bytes_written += n
        self._since[self._at[memory] + 1] += n
        self._moved = True

    def add(self, moved: np.ndarray) -> None:
        """The bytes read and written of every memory at once ((len(MEMORIES), 2), records.MEMORIES'
        order), as read() and write() of each."""
        flat = moved.ravel().tolist()
        for b, r, w in zip(self.buffers.values(), flat[0::2], flat[1::2]):
            b.bytes_read += r
            b.bytes_written += w
        self._since = [a + b for a, b in zip(self._since, flat)]
        self._moved = True

    def take(self) -> Traffic:
        """What was read and written per memory since the last take (or since the start)."""
        if not self._moved:
            return NO_TRAFFIC
        self._moved, since = False, self._since
        if not any(since):  # (bytes counted as none)
            return NO_TRAFFIC
        self._since = [0] * len(since)
        return Traffic(np.array(since, np.int64).reshape(len(MEMORIES), 2))


class StatsCollector:
    """Snapshots the work records of named units at every frame boundary and writes stats.json."""

    def __init__(self, records: dict[str, WorkRecord]):
        self.records = records
        self.frames: list[dict[str, int]] = []
        self._last = {name: r.copy() for name, r in records.items()}
        self.timing_totals: dict = {}
        self.timing_schema: dict = {}
        self.clock_mhz = 0.0
        self.machine_info: dict = {}  # what the machine adds to stats.json's run (its sample memory, if any)

    def add_timing(self, frames: list[tuple[dict, list[dict], list]], totals: dict, schema: dict,
                   clock_mhz: float, draw_columns: tuple[str, ...] = ()) -> None:
        """The timing model's figures: per frame (with its passes and its draw calls' rows, whose
        columns are draw_columns) and for the whole run."""
        if len(frames) != len(self.frames):  # pragma: no cover - both count the swaps
            raise AssertionError(f"timing has {len(frames)} frames, the work records {len(self.frames)}")
        for frame, (figures, passes, draws) in zip(self.frames, frames):
            if figures:  # none when the machine ran without its timing model
                frame["timing"] = figures
                frame["passes"] = passes
                frame["draw_calls"] = {"columns": list(draw_columns), "rows": draws}
        self.timing_totals, self.timing_schema, self.clock_mhz = totals, schema, clock_mhz

    def totals(self) -> dict[str, int]:
        out = {}
        for name, r in self.records.items():
            out.update(r.values(name))
        return out

    def end_frame(self, extra: dict | None = None) -> dict[str, int]:
        # (the loop's, at every swap: lit-mesh's 63 records and 487 counters took 0.6 ms by
        # dataclasses.fields and fresh records, 2% of its run; 0.18 ms now)
        frame = {}
        for name, r in self.records.items():
            frame.update(r.since(self._last[name], name))
            self._last[name] = r.copy()
        self.frames.append({**(extra or {}), "stats": frame})
        return frame

    def schema(self) -> dict[str, dict[str, str]]:
        out = {}
        for name, r in self.records.items():
            out.update(type(r).schema(name))
        out.update(self.timing_schema)
        return out

    def document(self, run: dict) -> dict:
        """stats.json as a dict: the run, the schema, the totals and the frames."""
        timing = {"time_base_mhz": self.clock_mhz} if self.timing_totals else {"timing": "off"}
        return {"format": STATS_FORMAT, "version": STATS_VERSION, "run": {**run, **self.machine_info, **timing},
                "schema": self.schema(), "totals": {**self.totals(), **self.timing_totals}, "frames": self.frames}

    def to_json(self, run: dict) -> str:
        return json.dumps(self.document(run), indent=1) + "\n"


def figures(doc: dict) -> dict[str, object]:
    """Every figure of a stats.json document under one flat name: the totals by their own names, then
    frame[i].NAME for each frame's work and timing, and frame[i].pass[j].NAME for its passes."""
    out = dict(doc.get("totals", {}))
    for i, frame in enumerate(doc.get("frames", [])):
        for part in ("stats", "timing"):
            out.update({f"frame[{i}].{k}": v for k, v in frame.get(part, {}).items()})
        for j, p in enumerate(frame.get("passes", [])):
            out.update({f"frame[{i}].pass[{j}].{k}": v for k, v in p["stats"].items()})
    return out


def _base_name(name: str) -> str:
    """The schema's name of a flat figure name (frame[0].pass[2].x -> x)."""
    return name.rsplit("].", 1)[-1] if name.startswith("frame[") else name


def to_text(doc: dict) -> str:
    """stats.txt: one `name value unit # description` line per figure (gem5's stats.txt layout)."""
    schema = doc.get("schema", {})
    run = doc.get("run", {})
    lines = [f"# archsim stats of {run.get('trace', '?')} on {run.get('machine', '?')} ({run.get('config', '?')})",
             "# name value unit # description (stats.json holds the same figures)"]
    flat = figures(doc)
    width = max((len(k) for k in flat), default=0)
    for name, value in flat.items():
        entry = schema.get(_base_name(name), {"unit": "-", "desc": ""})
        shown = f"{value:.6g}" if isinstance(value, float) else str(value if value != "" else "-")
        lines.append(f"{name:<{width}} {shown:>14} {entry['unit']:<10} # {entry['desc']}")
    return "\n".join(lines) + "\n"
