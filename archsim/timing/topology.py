"""The VGX's timing network as data: its units, how they connect, and their cost tables.

TOPOLOGY lists the timed units, upstream to downstream, each with its upstream unit, its replica
count (a config field: how many there are behind each upstream unit), the config field of its input
FIFO's depth, and its cost table: one entry per item kind the unit serves, naming the config field
that holds the item's cost in cycles of the unit's clock (or, for a rate, items per cycle: its cost is
the reciprocal). The host is a timed unit outside the network: it issues the network's source items
and does software accumulation (accum.implementation = "software").

Everything else is derived (Layout): the network's unit ids and names (`span_processor[3]`), the
parent-unit and FIFO-depth arrays, the stats names, the model clock (the least common multiple of
the unit clocks) and each unit's costs as exact integers of model ticks. A cost table that names a
field its config section does not have, or a section with a cost field that no item kind uses, is a
ConfigError naming the key: every number of a timed section is a cost of something, exactly once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from fractions import Fraction

import numpy as np

from archsim.core.config import Config
from archsim.core.errors import ConfigError


@dataclass(frozen=True)
class Cost:
    """A cost table entry: the config field of the unit's section, cycles per item (or items per cycle)."""

    key: str
    rate: bool = False


@dataclass(frozen=True)
class UnitSpec:
    name: str  # the unit's config section and stats name
    upstream: str | None  # None: a source, fed by the host
    costs: dict[str, Cost]  # item kind -> its cost's config field
    replicas: str | None = None  # "section.field": how many behind each upstream unit (None: one)
    fifo: str | None = None  # field of the unit's section: its input FIFO's depth in items (None: a source)
    in_network: bool = True  # False: the host, timed outside the network


def _cycles(*kinds: str, **renamed: str) -> dict[str, Cost]:
    """Cost entries whose fields are `<kind>_cycles`, and renamed ones (kind=field)."""
    return {**{k: Cost(f"{k}_cycles") for k in kinds}, **{k: Cost(v) for k, v in renamed.items()}}


ACCUM_OPS = ("clear", "accumulate", "clear_accumulate", "load", "add", "mult", "return", "convolve")

TOPOLOGY: tuple[UnitSpec, ...] = (
    UnitSpec("host", None, {"read": Cost("read_cycles_per_pixel"),
                            **{op: Cost(f"{op}_cycles_per_pixel") for op in ACCUM_OPS}}, in_network=False),
    UnitSpec("geometry_engine", None, _cycles("vertex", "light", "clip", "pixel", "command")),
    UnitSpec("vertex_reorganizer", "geometry_engine", _cycles("vertex", "command"), fifo="fifo_depth"),
    UnitSpec("poly_engine", "vertex_reorganizer", _cycles("triangle", "command"), fifo="fifo_depth"),
    UnitSpec("area_engine", "poly_engine", _cycles("span", "command"), fifo="fifo_depth"),
    UnitSpec("span_processor", "area_engine", _cycles("span", "fragment", "command"),
             replicas="raster.span_processors", fifo="fifo_depth"),
    UnitSpec("image_engine", "span_processor",
             {**_cycles("fragment", "blend", "pixel_write", "command",
                        *(op for op in ACCUM_OPS if op != "clear")),
              "byte": Cost("memory_bytes_per_cycle", rate=True),
              "fast_clear_pixel": Cost("fast_clear_pixels_per_cycle", rate=True),
              "accum_clear_pixel": Cost("accum_clear_pixels_per_cycle", rate=True)},
             replicas="raster.image_engines_per_span_processor", fifo="fifo_depth"),
)


class UnitCosts:
    """One unit's cost table as exact integers: q[kind] is the item's cost in 1/denominator model ticks."""

    def __init__(self, values: dict[str, Fraction], ticks_per_cycle: int):
        scaled = {k: v * ticks_per_cycle for k, v in values.items()}
        self.denominator = math.lcm(*(v.denominator for v in scaled.values()))
        self.q = {k: int(v * self.denominator) for k, v in scaled.items()}

    def ticks(self, num) -> np.ndarray:
        """Service ticks of items whose cost is num / denominator ticks: rounded up, at least 1."""
        num = np.asarray(num, np.int64)
        return np.maximum(1, -((-num) // self.denominator))


def _config_field(config: Config, dotted: str):
    section, key = dotted.split(".")
    return getattr(getattr(config, section), key)


def cost_values(spec: UnitSpec, section) -> dict[str, Fraction]:
    """The spec's cost table read from its config section as exact decimals (0.8 cycles is 4/5); a
    missing or unknown entry is a ConfigError naming the key."""
    names = {f.name for f in fields(section)}
    for kind, cost in spec.costs.items():
        if cost.key not in names:
            raise ConfigError(f"{spec.name}.{cost.key}: the timing topology's cost of {kind!r} items names a "
                              f"field the [{spec.name}] section does not have")
    used = {cost.key for cost in spec.costs.values()} | {"clock_mhz", spec.fifo}
    for name in sorted(names - used):
        raise ConfigError(f"{spec.name}.{name}: a field of a timed section that is not the cost of any item "
                          f"kind of the timing topology (archsim/timing/topology.py)")
    out = {}
    for kind, cost in spec.costs.items():
        value = Fraction(str(getattr(section, cost.key)))
        out[kind] = 1 / value if cost.rate else value
    return out


@dataclass
class Layout:
    """The topology laid out for one config: unit ids, names, parent and FIFO arrays, clocks, costs."""

    unit_names: tuple[str, ...]  # the network's units, then "host"
    parent_unit: np.ndarray  # (network units,) int64, -1 for a source
    fifo_depth: np.ndarray  # (network units,) int64 (1 for a source, which has no FIFO)
    first: dict[str, int]  # spec name -> id of its first replica
    count: dict[str, int]  # spec name -> number of replicas
    clock_khz: int  # the model clock: the least common multiple of the unit clocks
    costs: dict[str, UnitCosts] = field(default_factory=dict)

    @property
    def network_names(self) -> tuple[str, ...]:
        return self.unit_names[:-1]

    @property
    def host(self) -> int:
        return len(self.unit_names) - 1


def layout(config: Config, topology: tuple[UnitSpec, ...] = TOPOLOGY) -> Layout:
    """Lay the topology out for the config (replica counts, FIFO depths, clocks and costs from it)."""
    names, parents, depths, first, count = [], [], [], {}, {}
    for spec in (s for s in topology if s.in_network):
        section = getattr(config, spec.name)
        per_parent = _config_field(config, spec.replicas) if spec.replicas else 1
        up = [-1] if spec.upstream is None else range(first[spec.upstream],
                                                      first[spec.upstream] + count[spec.upstream])
        first[spec.name], count[spec.name] = len(names), len(up) * per_parent
        for k in range(count[spec.name]):
            names.append(f"{spec.name}[{k}]" if spec.replicas else spec.name)
            parents.append(up[k // per_parent])
            depths.append(getattr(section, spec.fifo) if spec.fifo else 1)
    khz = {s.name: int(round(getattr(config, s.name).clock_mhz * 1000)) for s in topology}
    clock_khz = math.lcm(*khz.values())
    out = Layout(tuple(names) + tuple(s.name for s in topology if not s.in_network),
                 np.array(parents, np.int64), np.array(depths, np.int64), first, count, clock_khz)
    out.costs = {s.name: UnitCosts(cost_values(s, getattr(config, s.name)), clock_khz // khz[s.name])
                 for s in topology}
    return out


def reference_markdown() -> str:
    """The network as configs/README.md shows it: each unit, its upstream, replicas, FIFO and costs."""
    out = ["## The timing network", "",
           "Generated from `archsim/timing/topology.py`, where the network is declared as data. Each timed unit",
           "is a server with its own clock; the units of the network are joined by input FIFOs of the given",
           "depth (blocking after service); the host issues the first unit's items and, with",
           "`accum.implementation = \"software\"`, does the accumulation ops itself. An item's cost is its",
           "kind's config field, in cycles of the unit's clock (a rate field: items per cycle).", "",
           "| unit | upstream | how many | FIFO | item kind: cost field |", "|---|---|---|---|---|"]
    for s in TOPOLOGY:
        where = s.upstream or ("(issues the sources)" if not s.in_network else "host")
        many = f"`{s.replicas}` per upstream unit" if s.replicas else "1"
        fifo = f"`{s.name}.{s.fifo}`" if s.fifo else "-"
        costs = ", ".join(f"{k}: `{c.key}`{' (rate)' if c.rate else ''}" for k, c in s.costs.items())
        out.append(f"| `{s.name}` | {where} | {many} | {fifo} | {costs} |")
    return "\n".join(out) + "\n"
