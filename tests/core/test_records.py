"""core/records.py: a batch's items cut at its calls are those calls' own items."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from archsim.core.records import DrawItems
from archsim.units.image_engine import FragmentOutcomes


@settings(max_examples=60)
@given(calls=st.lists(st.tuples(st.integers(0, 6), st.lists(st.lists(st.integers(1, 4), max_size=3), max_size=4)),
                      min_size=1, max_size=5), seed=st.integers(0, 100))
def test_a_batchs_items_cut_at_its_calls_are_each_calls_own(calls, seed):
    """Items made call by call (each call's vertices, its triangles completed at them, their spans and
    fragments) and joined as a batch's are (each call's indices after the ones before's): cutting the
    batch at the calls' vertices gives each call's own items back, with the lights asked for."""
    r = np.random.default_rng(seed)
    own, v = [], 0
    for n, tris in calls:
        tris = tris[:n] if n else []  # (a triangle is completed at one of the call's vertices)
        tv = np.sort(r.integers(0, max(n, 1), len(tris))) if n else np.zeros(0, np.int64)
        lengths = [np.array(t, np.int64) for t in tris]
        st_ = np.concatenate([np.full(len(t), k) for k, t in enumerate(lengths)]).astype(np.int64) if tris else \
            np.zeros(0, np.int64)
        sl = np.concatenate(lengths) if tris else np.zeros(0, np.int64)
        nf = int(sl.sum())
        own.append(DrawItems(vertices=n, lights=1, clipped_at_vertex=r.integers(0, 2, n),
                             triangle_vertex=tv.astype(np.int64), span_triangle=st_, span_length=sl,
                             engine=r.integers(0, 20, nf), outcomes=FragmentOutcomes(
                                 result=r.integers(0, 3, nf).astype(np.int8), accesses=np.zeros((3, 5, 2), np.int64),
                                 blends=np.zeros(3, np.int64))))
    t = 0
    parts = {"clipped_at_vertex": [], "triangle_vertex": [], "span_triangle": [], "span_length": [], "engine": [],
             "result": []}
    for d in own:
        parts["clipped_at_vertex"].append(d.clipped_at_vertex)
        parts["triangle_vertex"].append(d.triangle_vertex + v)
        parts["span_triangle"].append(d.span_triangle + t)
        parts["span_length"].append(d.span_length)
        parts["engine"].append(d.engine)
        parts["result"].append(d.outcomes.result)
        v, t = v + d.vertices, t + len(d.triangle_vertex)
    batch = DrawItems(vertices=v, lights=1, clipped_at_vertex=np.concatenate(parts["clipped_at_vertex"]),
                      triangle_vertex=np.concatenate(parts["triangle_vertex"]),
                      span_triangle=np.concatenate(parts["span_triangle"]), span_length=np.concatenate(parts["span_length"]),
                      engine=np.concatenate(parts["engine"]), outcomes=FragmentOutcomes(
                          result=np.concatenate(parts["result"]), accesses=np.zeros((3, 5, 2), np.int64),
                          blends=np.zeros(3, np.int64)))
    v = 0
    for d in own:
        got = batch.calls(v, v + d.vertices, 3)
        assert got.vertices == d.vertices and got.lights == 3
        for name in ("clipped_at_vertex", "triangle_vertex", "span_triangle", "span_length", "engine"):
            assert np.array_equal(getattr(got, name), getattr(d, name)), name
        assert np.array_equal(got.outcomes.result, d.outcomes.result)
        v += d.vertices
