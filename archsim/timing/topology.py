"""The VGX's timing network as data: its units, how they connect, and their cost tables.

TOPOLOGY lists the timed units, upstream to downstream, each with its upstream unit, its replica
count (a config field: how many there are behind each upstream unit), the config field of its input
FIFO's depth, and its cost table: one entry per item kind the unit serves, saying how the item's cost
in cycles of the unit's clock follows from the unit's config fields (a field; a rate, items per
cycle; bytes over bytes per cycle; a host program's instructions times their cycles). The host is the
network's source: it sends every command, vertex and pixel row over its bus, and does software
accumulation (accum.implementation = "software") between them.

Everything else is derived (Layout): the network's unit ids and names (`span_processor[3]`), the
parent-unit and FIFO-depth arrays, the stats names, the common time base (the least common multiple
of the unit clocks), each unit's clock period and clock-crossing latency in its ticks, and each
unit's costs as exact integers of its own cycles. A cost table that names a
field its config section does not have, or a section with a cost field that no item kind uses, is a
ConfigError naming the key: every number of a timed section is a cost of something, exactly once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from fractions import Fraction

import numpy as np

from archsim.core.config import MAX_COST, Config
from archsim.core.errors import ConfigError
from archsim.core.records import MEMORIES, Traffic


@dataclass(frozen=True)
class Cost:
    """A cost table entry: an item kind's cost in cycles of its unit's clock, from the unit's config
    section: a sum of products of fields (terms; the empty product is 1), divided by the field `per`
    if one is given (a rate: items per cycle, or bytes over bytes per cycle)."""

    terms: tuple[tuple[str, ...], ...]
    per: str | None = None

    @classmethod
    def cycles(cls, key: str) -> Cost:
        return cls(((key,),))

    @classmethod
    def rate(cls, key: str) -> Cost:
        """One item at `key` items per cycle."""
        return cls(((),), key)

    @classmethod
    def over(cls, amount: str, per: str) -> Cost:
        """`amount` (bytes, say) at `per` of them per cycle."""
        return cls(((amount,),), per)

    @classmethod
    def program(cls, op: str) -> Cost:
        """A host program per pixel: its loads, stores, multiplies and other instructions, each count
        times its instruction's cycles."""
        return cls(tuple((f"{op}_{count}", f"{latency}_cycles") for count, latency in
                         (("loads", "load"), ("stores", "store"), ("multiplies", "multiply"), ("alu", "alu"))))

    def keys(self) -> set[str]:
        return {k for term in self.terms for k in term} | ({self.per} if self.per else set())

    def value(self, section) -> Fraction:
        """The cost read from the section, exactly (decimal values as written: 0.8 cycles is 4/5)."""
        field_value = lambda k: Fraction(str(getattr(section, k)))  # noqa: E731
        total = sum((math.prod((field_value(k) for k in term), start=Fraction(1)) for term in self.terms),
                    Fraction(0))
        return total / field_value(self.per) if self.per else total


@dataclass(frozen=True)
class UnitSpec:
    name: str  # the unit's config section and stats name
    upstream: str | None  # None: the source, the host
    costs: dict[str, Cost]  # item kind -> its cost
    replicas: str | None = None  # "section.field": how many behind each upstream unit (None: one)
    fifo: str | None = None  # field of the unit's section: its input FIFO's depth in items (None: a source)


def _cycles(*kinds: str, **renamed: str) -> dict[str, Cost]:
    """Cost entries whose fields are `<kind>_cycles`, and renamed ones (kind=field)."""
    return {**{k: Cost.cycles(f"{k}_cycles") for k in kinds}, **{k: Cost.cycles(v) for k, v in renamed.items()}}


ACCUM_OPS = ("clear", "accumulate", "clear_accumulate", "load", "add", "mult", "return", "convolve")
# The framebuffer memories an item can access, in records.MEMORIES order; an image engine access is one
# pixel's value (the accumulation buffer's per 64 bits: 4 components of 16 bits).
ACCESS = {"colour": "colour_access_cycles", "depth": "depth_access_cycles", "stencil": "stencil_access_cycles",
          "accum": "accum_access_cycles", "texture": "texture_access_cycles"}

TOPOLOGY: tuple[UnitSpec, ...] = (
    UnitSpec("host", None, {"command": Cost.over("command_bytes", "bus_bytes_per_cycle"),
                            "vertex": Cost.over("vertex_bytes", "bus_bytes_per_cycle"),
                            "normal": Cost.over("normal_bytes", "bus_bytes_per_cycle"),
                            "texcoord": Cost.over("texcoord_bytes", "bus_bytes_per_cycle"),
                            "pixel": Cost.over("pixel_bytes", "bus_bytes_per_cycle"),
                            "read": Cost.cycles("read_cycles_per_pixel"),
                            "byte": Cost.rate("memory_bytes_per_cycle"),
                            **{op: Cost.program(op) for op in ACCUM_OPS}}),
    UnitSpec("geometry_engine", "host", _cycles("vertex", "light", "clip", "pixel", "command"), fifo="fifo_depth"),
    UnitSpec("vertex_reorganizer", "geometry_engine", _cycles("vertex", "command"), fifo="fifo_depth"),
    UnitSpec("poly_engine", "vertex_reorganizer", _cycles("triangle", "command"), fifo="fifo_depth"),
    UnitSpec("area_engine", "poly_engine", _cycles("span", "command"), fifo="fifo_depth"),
    UnitSpec("span_processor", "area_engine", _cycles("span", "fragment", "command"),
             replicas="raster.span_processors", fifo="fifo_depth"),
    UnitSpec("image_engine", "span_processor",
             {**_cycles("fragment", "blend", "pixel_write", "command", "sample", "resolve", "texture",
                        *(op for op in ACCUM_OPS if op != "clear"), rmw="rmw_turnaround_cycles"),
              **{f"{m}_access": Cost.cycles(key) for m, key in ACCESS.items()},
              "fast_clear_pixel": Cost.rate("fast_clear_pixels_per_cycle"),
              "accum_clear_pixel": Cost.rate("accum_clear_pixels_per_cycle")},
             replicas="raster.image_engines_per_span_processor", fifo="fifo_depth"),
)


# The largest denominator of a unit's exact cost table. Costs are exact decimals as written (0.8 cycles
# is 4/5); their least common multiple is the table's denominator. Costs written with many digits (a
# script's 16.000000000000004) would multiply into denominators past int64, so past this one each
# cost is rounded to the nearest 1/MAX_COST_DENOMINATOR cycle instead.
MAX_COST_DENOMINATOR = 10**6


class UnitCosts:
    """One unit's cost table as exact integers: q[kind] is the item's cost in 1/denominator cycles of
    the unit's clock; an item's service is its cost rounded up once to whole cycles (at least one),
    each period ticks of the common time base. The denominator is at most MAX_COST_DENOMINATOR."""

    def __init__(self, values: dict[str, Fraction], period: int):
        self.period = period
        self._ticks: dict[int, np.int64] = {}  # ticks() of single costs
        self.denominator = math.lcm(*(v.denominator for v in values.values()))
        if self.denominator > MAX_COST_DENOMINATOR:
            self.denominator = MAX_COST_DENOMINATOR
            self.q = {k: round(v * self.denominator) for k, v in values.items()}
        else:
            self.q = {k: int(v * self.denominator) for k, v in values.items()}

    def cycles(self, num) -> np.ndarray:
        """Whole cycles of items whose cost is num / denominator cycles: rounded up, at least 1."""
        if np.ndim(num) == 0 and not 0 <= int(num) <= MAX_TICKS:
            raise ValueError(_overflow(int(num)))
        num = np.asarray(num, np.int64)
        return np.maximum(1, -((-num) // self.denominator))

    def ticks(self, num) -> np.ndarray:
        """Service ticks of items whose cost is num / denominator cycles (cycles() of them); ValueError
        if they would leave MAX_TICKS. A single cost's ticks are kept (a draw call asks for the same few
        costs every time)."""
        if np.ndim(num) == 0:
            t = self._ticks.get(num)
            if t is None:
                t = self._ticks[num] = self._array_ticks(num)
            return t
        return self._array_ticks(num)

    def _array_ticks(self, num) -> np.ndarray:
        cycles = self.cycles(num)
        if cycles.size and int(cycles.max()) > MAX_TICKS // self.period:
            raise ValueError(_overflow(int(cycles.max()) * self.period))
        return cycles * self.period


# The largest number of ticks (of the common time base) any item or the whole run may take: int64 with
# headroom for sums. An absurd cost on a large window is an error naming the command, not a wrapped time.
MAX_TICKS = 2**60
# the outcome tables' costs kept at most (Layout.fragment_costs): a frame has a handful of fragment states, a
# batch of calls of several states one table of them all
FRAGMENT_TABLES_KEPT = 1024


def _overflow(ticks: int) -> str:
    return (f"its timing ({ticks:.3g} ticks) overflows the timing model's int64 time (MAX_TICKS = 2**60): "
            f"the config's costs are too large for this many pixels")


def _config_field(config: Config, dotted: str):
    section, key = dotted.split(".")
    return getattr(getattr(config, section), key)


def cost_values(spec: UnitSpec, section) -> dict[str, Fraction]:
    """The spec's cost table read from its config section as exact decimals (0.8 cycles is 4/5); a
    missing or unknown entry is a ConfigError naming the key."""
    names = {f.name for f in fields(section)}
    for kind, cost in spec.costs.items():
        for key in sorted(cost.keys() - names):
            raise ConfigError(f"{spec.name}.{key}: the timing topology's cost of {kind!r} items names a "
                              f"field the [{spec.name}] section does not have")
    used = set().union(*(cost.keys() for cost in spec.costs.values())) | {"clock_mhz", "crossing_cycles", spec.fifo}
    for name in sorted(names - used):
        raise ConfigError(f"{spec.name}.{name}: a field of a timed section that is not the cost of any item "
                          f"kind of the timing topology (archsim/timing/topology.py)")
    return {kind: cost.value(section) for kind, cost in spec.costs.items()}


@dataclass
class Layout:
    """The topology laid out for one config: unit ids, names, parent and FIFO arrays, the common time
    base, each unit's clock period and crossing latency in its ticks, and the costs."""

    unit_names: tuple[str, ...]  # the network's units, the host first
    parent_unit: np.ndarray  # (units,) int64, -1 for the source
    fifo_depth: np.ndarray  # (units,) int64 (1 for the source, which has no FIFO)
    period: np.ndarray  # (units,) int64: ticks of the common time base per cycle of the unit's clock
    latency: np.ndarray  # (units,) int64: ticks before an item from another clock domain can start
    first: dict[str, int]  # spec name -> id of its first replica
    count: dict[str, int]  # spec name -> number of replicas
    clock_khz: int  # the common time base: the least common multiple of the unit clocks
    unit_mhz: tuple[float, ...]  # (units,) each unit's own clock
    bytes_per_access: dict[str, int]  # per framebuffer memory: the bytes of one image engine access
    costs: dict[str, UnitCosts] = field(default_factory=dict)
    _fragment_costs: dict = field(default_factory=dict, repr=False, compare=False)  # _fragment_entry's

    def fragment_costs(self, o) -> np.ndarray:
        """A fragment's cost per outcome code ((3,), or (3 k,) for a batch of k fragment states:
        FragmentOutcomes), in 1/denominator image engine cycles: its cycles, its
        blends, and its memory accesses (each buffer read and written, a turnaround per buffer both
        read and written). Kept per outcome tables, so the array is shared: read it only."""
        return self._fragment_entry(o)[0]

    def fragment_ticks(self, o) -> np.ndarray:
        """fragment_costs as image engine ticks (UnitCosts.ticks), kept with them: read it only."""
        entry = self._fragment_entry(o)
        if entry[1] is None:  # (made when first asked for: their ValueError past MAX_TICKS is the asker's)
            entry[1] = self.costs["image_engine"].ticks(entry[0])
        return entry[1]

    def _fragment_entry(self, o) -> list:
        """[costs, ticks or None] of the outcome tables (a frame has a handful of fragment states)."""
        key = (o.accesses.tobytes(), o.blends.tobytes())
        entry = self._fragment_costs.get(key)
        if entry is None:
            if len(self._fragment_costs) >= FRAGMENT_TABLES_KEPT:  # (batches of many states make many tables)
                self._fragment_costs.clear()
            ie = self.costs["image_engine"].q
            access = np.array([ie[f"{m}_access"] for m in MEMORIES], np.int64)
            reads, writes = o.accesses[:, :, 0], o.accesses[:, :, 1]
            entry = self._fragment_costs[key] = [ie["fragment"] + o.blends * ie["blend"] + (reads + writes) @ access
                                                 + np.minimum(reads, writes).sum(axis=1) * ie["rmw"], None]
        return entry

    def memory_cost(self, traffic: Traffic, memories=MEMORIES) -> Fraction:
        """The image engines' cost of a box operation's accesses to the memories, in 1/denominator
        cycles, summed over its pixels: the bytes per memory as accesses of that memory, and a
        turnaround for every access a read was followed by a write of."""
        ie, per = self.costs["image_engine"].q, self.bytes_per_access
        total = Fraction(0)
        for k, m in enumerate(MEMORIES):
            if m not in memories:
                continue
            read, written = (int(b) for b in traffic.bytes[k])
            total += Fraction(read + written, per[m]) * ie[f"{m}_access"]
            total += Fraction(min(read, written), per[m]) * ie["rmw"]
        return total


# The common time base's limit: with ticks of at most 100 GHz, int64 holds 2.9 years of modelled time.
MAX_TIME_BASE_KHZ = 100_000_000


def layout(config: Config, topology: tuple[UnitSpec, ...] = TOPOLOGY) -> Layout:
    """Lay the topology out for the config (replica counts, FIFO depths, clocks and costs from it)."""
    khz = {s.name: int(round(getattr(config, s.name).clock_mhz * 1000)) for s in topology}
    clock_khz = math.lcm(*khz.values())
    if clock_khz > MAX_TIME_BASE_KHZ:
        clocks = ", ".join(f"{name}.clock_mhz = {k / 1000:g}" for name, k in khz.items())
        raise ConfigError(f"{topology[0].name}.clock_mhz: the unit clocks' least common multiple, the timing "
                          f"model's common time base, would be {clock_khz / 1000:.4g} MHz, above "
                          f"{MAX_TIME_BASE_KHZ / 1000:g} MHz; choose clocks with a larger common divisor ({clocks})")
    names, parents, depths, periods, latencies, mhz, first, count = [], [], [], [], [], [], {}, {}
    for spec in topology:
        section = getattr(config, spec.name)
        per_parent = _config_field(config, spec.replicas) if spec.replicas else 1
        up = [-1] if spec.upstream is None else range(first[spec.upstream],
                                                      first[spec.upstream] + count[spec.upstream])
        first[spec.name], count[spec.name] = len(names), len(up) * per_parent
        period = clock_khz // khz[spec.name]
        crossing = spec.upstream is not None and khz[spec.upstream] != khz[spec.name]
        for k in range(count[spec.name]):
            names.append(f"{spec.name}[{k}]" if spec.replicas else spec.name)
            parents.append(up[k // per_parent])
            depths.append(getattr(section, spec.fifo) if spec.fifo else 1)
            periods.append(period)
            latencies.append(section.crossing_cycles * period if crossing else 0)
            mhz.append(section.clock_mhz)
    fb, accum = config.framebuffer, config.accum
    out = Layout(tuple(names), np.array(parents, np.int64), np.array(depths, np.int64), np.array(periods, np.int64),
                 np.array(latencies, np.int64), first, count, clock_khz, tuple(mhz),
                 {"colour": 4, "depth": (fb.depth_bits + 7) // 8, "stencil": 1, "accum": 8, "texture": 4})
    del accum  # the accumulation access is per 64 bits whatever accum.bits is (ACCESS)
    out.costs = {s.name: UnitCosts(cost_values(s, getattr(config, s.name)), clock_khz // khz[s.name])
                 for s in topology}
    return out


def _cost_text(cost: Cost) -> str:
    body = " + ".join(" x ".join(f"`{k}`" for k in term) or "1" for term in cost.terms)
    return f"{body} / `{cost.per}`" if cost.per else body


def reference_markdown() -> str:
    """The network as configs/README.md shows it: each unit, its upstream, replicas, FIFO and costs."""
    out = ["## The timing network", "",
           "Generated from `archsim/timing/topology.py`, where the network is declared as data. Each timed unit",
           "is a server with its own clock, starting and handing on items on its own clock edges; the units",
           "are joined by input FIFOs of the given depth (blocking after service), and an item crossing into",
           "a unit with another clock waits that unit's `crossing_cycles` first. The host is the source: it",
           "sends every command, vertex and pixel row over its bus and does software accumulation. An item",
           "kind's cost is read from the unit's section, in cycles of the unit's clock; an item's cycles are",
           "the sum of its costs rounded up once to whole cycles, at least one. Times are kept in ticks of a",
           "common time base, the least common multiple of the unit clocks. Every figure of a cost table is",
           f"finite and, except the rates (`*_per_cycle`), at most `MAX_COST` = {MAX_COST:,} (archsim/core/config.py); a table whose exact costs'",
           f"denominators have a least common multiple above `MAX_COST_DENOMINATOR` = {MAX_COST_DENOMINATOR:,}",
           "(costs written with many digits) has each cost rounded to the nearest 1/MAX_COST_DENOMINATOR cycle.", "",
           "| unit | upstream | how many | FIFO | item kind: cost |", "|---|---|---|---|---|"]
    for s in TOPOLOGY:
        many = f"`{s.replicas}` per upstream unit" if s.replicas else "1"
        fifo = f"`{s.name}.{s.fifo}`" if s.fifo else "-"
        costs = ", ".join(f"{k}: {_cost_text(c)}" for k, c in s.costs.items())
        out.append(f"| `{s.name}` | {s.upstream or '(the source)'} | {many} | {fifo} | {costs} |")
    return "\n".join(out) + "\n"
