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
    singles = ["geometry_engine", "vertex_reorganizer", "poly_engine", "area_engine"]
    want = singles + [f"span_processor[{i}]" for i in range(n_sp)] + [f"image_engine[{j}]"
                                                                      for j in range(n_sp * n_ie)]
    assert lay.network_names == tuple(want) and lay.unit_names[-1] == "host"
    assert lay.count == {"geometry_engine": 1, "vertex_reorganizer": 1, "poly_engine": 1, "area_engine": 1,
                         "span_processor": n_sp, "image_engine": n_sp * n_ie}
    # every unit's upstream, by name: the chain, then each engine behind span processor j // n_ie
    parent = [None if p < 0 else want[p] for p in lay.parent_unit]
    assert parent[:4] == [None] + singles[:3]
    assert parent[4:4 + n_sp] == ["area_engine"] * n_sp
    assert parent[4 + n_sp:] == [f"span_processor[{j // n_ie}]" for j in range(n_sp * n_ie)]
    depth = dict(zip(want, lay.fifo_depth.tolist()))
    assert depth["span_processor[0]"] == sp_fifo and depth[f"image_engine[{n_sp * n_ie - 1}]"] == ie_fifo
    assert depth["vertex_reorganizer"] == cfg.vertex_reorganizer.fifo_depth


@pytest.mark.parametrize("name", ["vgx", "vgx-base", "gt", "gl-mesa"])
def test_every_cost_is_the_config_value_in_exact_model_ticks(name):
    cfg = load_config(ROOT / "configs" / f"{name}.toml")
    lay = layout(cfg)
    for spec in TOPOLOGY:
        section = getattr(cfg, spec.name)
        ticks_per_cycle = lay.clock_khz // round(section.clock_mhz * 1000)
        costs = lay.costs[spec.name]
        for kind, cost in spec.costs.items():
            value = Fraction(str(getattr(section, cost.key)))
            want = (1 / value if cost.rate else value) * ticks_per_cycle
            assert Fraction(costs.q[kind], costs.denominator) == want, (spec.name, kind)


@given(st.lists(st.integers(1000, 200000), min_size=len(TOPOLOGY), max_size=len(TOPOLOGY)))
def test_the_model_clock_is_the_least_common_multiple_of_the_unit_clocks(khz):
    cfg = config_from_dict({s.name: {"clock_mhz": k / 1000} for s, k in zip(TOPOLOGY, khz)})
    clock = layout(cfg).clock_khz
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
    broken = _replace("poly_engine", costs={**spec.costs, "triangle": Cost("triangle_cycle")})
    with pytest.raises(ConfigError, match=r"^poly_engine\.triangle_cycle: .*'triangle'"):
        layout(config_from_dict({}), broken)


def test_a_cost_field_no_item_kind_uses_is_a_config_error_naming_the_key():
    spec = next(s for s in TOPOLOGY if s.name == "image_engine")
    costs = {k: v for k, v in spec.costs.items() if k != "blend"}
    with pytest.raises(ConfigError, match=r"^image_engine\.blend_cycles: .*not the cost of any item kind"):
        layout(config_from_dict({}), _replace("image_engine", costs=costs))
