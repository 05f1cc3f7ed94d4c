"""The timing network as data (archsim/timing/topology.py): the layout derived from it for any replica
counts, cost tables read exactly from the config, and a missing or unknown cost entry as a ConfigError
naming the key."""

from __future__ import annotations

import dataclasses
from fractions import Fraction
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from archsim.core.config import config_from_dict, load_config
from archsim.core.errors import ConfigError
from archsim.timing.topology import TOPOLOGY, Cost, UnitSpec, layout

ROOT = Path(__file__).resolve().parents[2]


@given(st.integers(1, 12), st.integers(1, 6), st.integers(1, 64), st.integers(1, 64))
def test_the_layout_follows_the_replica_counts_and_fifo_depths(n_sp, n_ie, sp_fifo, ie_fifo):
    cfg = config_from_dict({"raster": {"span_processors": n_sp, "image_engines_per_span_processor": n_ie},
                            "span_processor": {"fifo_depth": sp_fifo}, "image_engine": {"fifo_depth": ie_fifo}})
    lay = layout(cfg)
    singles = ["host", "geometry_engine", "vertex_reorganizer", "poly_engine", "area_engine"]
    want = singles + [f"span_processor[{i}]" for i in range(n_sp)] + [f"image_engine[{j}]"
                                                                      for j in range(n_sp * n_ie)]
    assert lay.unit_names == tuple(want)
    assert lay.count == {"host": 1, "geometry_engine": 1, "vertex_reorganizer": 1, "poly_engine": 1,
                         "area_engine": 1, "span_processor": n_sp, "image_engine": n_sp * n_ie}
    # every unit's upstream, by name: the chain from the host, then each engine behind span processor j // n_ie
    parent = [None if p < 0 else want[p] for p in lay.parent_unit]
    assert parent[:5] == [None] + singles[:4]
    assert parent[5:5 + n_sp] == ["area_engine"] * n_sp
    assert parent[5 + n_sp:] == [f"span_processor[{j // n_ie}]" for j in range(n_sp * n_ie)]
    depth = dict(zip(want, lay.fifo_depth.tolist()))
    assert depth["span_processor[0]"] == sp_fifo and depth[f"image_engine[{n_sp * n_ie - 1}]"] == ie_fifo
    assert depth["vertex_reorganizer"] == cfg.vertex_reorganizer.fifo_depth


@pytest.mark.parametrize("name", ["vgx", "vgx-base", "gt", "gl-mesa"])
def test_every_cost_is_the_config_value_in_exact_unit_cycles(name):
    cfg = load_config(ROOT / "configs" / f"{name}.toml")
    lay = layout(cfg)
    exact = lambda section, key: Fraction(str(getattr(section, key)))  # noqa: E731
    for spec in TOPOLOGY:
        section = getattr(cfg, spec.name)
        costs = lay.costs[spec.name]
        assert costs.period == lay.clock_khz // round(section.clock_mhz * 1000)
        for kind in spec.costs:
            got = Fraction(costs.q[kind], costs.denominator)
            key = f"{kind}_cycles"
            if hasattr(section, key) and kind not in ("load", "clear"):  # a cycles field of the kind's name
                assert got == exact(section, key), (spec.name, kind)
    host, ie = cfg.host, cfg.image_engine
    h, i = lay.costs["host"], lay.costs["image_engine"]
    cost = lambda c, kind: Fraction(c.q[kind], c.denominator)  # noqa: E731
    assert cost(h, "vertex") == exact(host, "vertex_bytes") / exact(host, "bus_bytes_per_cycle")
    assert cost(h, "accumulate") == sum(exact(host, f"accumulate_{n}") * exact(host, f"{k}_cycles") for n, k in
                                        (("loads", "load"), ("stores", "store"), ("multiplies", "multiply"),
                                         ("alu", "alu")))
    assert cost(i, "fast_clear_pixel") == 1 / exact(ie, "fast_clear_pixels_per_cycle")
    assert cost(i, "depth_access") == exact(ie, "depth_access_cycles")


@given(st.integers(0, 10**6))
def test_an_item_costs_whole_cycles_of_its_unit_rounded_up_once(num):
    lay = layout(config_from_dict({}))
    c = lay.costs["image_engine"]
    cycles = int(c.cycles(num))
    assert cycles == max(1, -(-num // c.denominator))  # the least whole number of cycles >= the cost
    assert int(c.ticks(num)) == cycles * c.period


@given(st.lists(st.sampled_from([1000, 2000, 2500, 8000, 10000, 12500, 16000, 20000, 25000, 33000, 40000, 50000,
                                  66000, 100000]), min_size=len(TOPOLOGY), max_size=len(TOPOLOGY)))
def test_the_model_clock_is_the_least_common_multiple_of_the_unit_clocks(khz):
    cfg = config_from_dict({s.name: {"clock_mhz": k / 1000} for s, k in zip(TOPOLOGY, khz)})
    lay = layout(cfg)
    clock = lay.clock_khz
    # every unit's period is its clock's in ticks; a crossing latency only where the clock changes
    for u, name in enumerate(lay.unit_names):
        spec = next(s for s in TOPOLOGY if name.split("[")[0] == s.name)
        assert lay.period[u] * round(getattr(cfg, spec.name).clock_mhz * 1000) == clock
        up = spec.upstream and round(getattr(cfg, spec.upstream).clock_mhz * 1000)
        same = not up or up == round(getattr(cfg, spec.name).clock_mhz * 1000)
        assert lay.latency[u] == (0 if same else getattr(cfg, spec.name).crossing_cycles * lay.period[u])
    assert all(clock % k == 0 for k in khz)  # every unit cycle is a whole number of model cycles
    # and no smaller clock would do: a prime factor of the lcm divides some unit's clock
    for p in {q for k in khz for q in _prime_factors(k)}:
        assert not all((clock // p) % k == 0 for k in khz)


def _prime_factors(n: int) -> set[int]:
    out, q = set(), 2
    while q * q <= n:
        while n % q == 0:
            out.add(q)
            n //= q
        q += 1
    return out | ({n} if n > 1 else set())


def _replace(name: str, **changes) -> tuple[UnitSpec, ...]:
    return tuple(dataclasses.replace(s, **changes) if s.name == name else s for s in TOPOLOGY)


def test_a_cost_entry_naming_a_missing_field_is_a_config_error_naming_the_key():
    spec = next(s for s in TOPOLOGY if s.name == "poly_engine")
    broken = _replace("poly_engine", costs={**spec.costs, "triangle": Cost.cycles("triangle_cycle")})
    with pytest.raises(ConfigError, match=r"^poly_engine\.triangle_cycle: .*'triangle'"):
        layout(config_from_dict({}), broken)


def test_a_cost_field_no_item_kind_uses_is_a_config_error_naming_the_key():
    spec = next(s for s in TOPOLOGY if s.name == "image_engine")
    costs = {k: v for k, v in spec.costs.items() if k != "blend"}
    with pytest.raises(ConfigError, match=r"^image_engine\.blend_cycles: .*not the cost of any item kind"):
        layout(config_from_dict({}), _replace("image_engine", costs=costs))


def test_clocks_whose_common_time_base_would_overflow_are_a_config_error():
    khz = [1000, 1001, 1073, 1145, 1297, 1333, 11327]  # nearly coprime: their lcm is about 2e19 kHz
    cfg = config_from_dict({s.name: {"clock_mhz": k / 1000} for s, k in zip(TOPOLOGY, khz)})
    with pytest.raises(ConfigError, match=r"^host\.clock_mhz: the unit clocks' least common multiple"):
        layout(cfg)
