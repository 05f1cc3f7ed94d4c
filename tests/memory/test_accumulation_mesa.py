"""archsim's "gl-mesa" accumulation buffer against readbacks of the real Mesa, byte for byte.

The fixture tests/memory/data/mesa_accum_vectors.npz holds recordings of Mesa 22.3.6 (Debian bookworm's
libosmesa6 22.3.6-1+deb12u2), made on 2026-12-13 by a probe script outside this repository. The probe
created an OSMesa context (OSMesaCreateContextExt, RGBA, no depth or stencil, 16 accumulation bits
per component) on a 256 x 2 RGBA8 (GL_UNSIGNED_BYTE) buffer, then ran each experiment -- a short list
of ops -- from the same start state: colour mask all true, scissor, dither and blend off. A "draw"
was glWindowPos2i(0, 0) then glDrawPixels of a whole-window RGBA8 image (read back to check it
landed unchanged); a "read" was glReadPixels of the whole window as RGBA / GL_UNSIGNED_BYTE; every
other op was the one GL call its name says (glClearAccum, glClear(GL_ACCUM_BUFFER_BIT), glAccum,
glColorMask, glScissor, glEnable/glDisable), with values passed as GLfloat, and glGetError checked
after each. The run was made under GALLIUM_DRIVER=llvmpipe and softpipe, and gave identical readbacks
(the accumulation buffer is core Mesa code on a malloc'd renderbuffer, src/mesa/main/accum.c).

The images: "ramp" puts every byte value 0..255 in every channel of both rows (so every RETURN
exercises all 256 inputs per channel), "white", and eight random images. Experiment groups:
a_* one ACCUM or LOAD at a weight, then several RETURNs; b_* N passes of ACCUM 1/N over one image;
b2_* N passes over N different images; c_* overflow: repeated ACCUM 1.0, ADD and MULT from a cleared
or loaded buffer, large weights; d_* glClearAccum values (clamping, FLOAT_TO_SHORT); e_* RETURN
scales above and below 1; f_* colour mask (applies to RETURN only), scissor (applies to every op),
dither and blend (no effect: RETURN bypasses the fragment pipeline); g_rand* random op chains (the
fixture keeps g_rand<k> for k % 5 == 0, 60 of the 300 recorded). Every other experiment is kept,
with every read whole (2 rows x 256 pixels x RGBA).

The fixture's encoding (also in its "provenance" JSON string): experiment j's ops are
op_code[op_start[j]:op_start[j+1]] (indexes into op_names) with four float32 arguments each in
op_args (draw: image index; clearaccum, colormask, scissor: their four values; ACCUM, LOAD, ADD, MULT,
RETURN: the value; read: the index of its readback; enable/disable: an index into caps). The readbacks
are stored channel-planar, reads_planar (n, 4, H, W) uint8, which compresses better; transposed back
they are (n, H, W, RGBA) with row 0 the bottom row, as archsim stores colour.

The replay drives archsim's units directly, as archsim/machine.py does. Two ops are not replayed:
"getclear" (glGetFloatv(GL_ACCUM_CLEAR_VALUE); archsim has no state query, and the recorded values are
kept in the fixture's getclears) and enable/disable DITHER/BLEND, which do not touch accumulation ops.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from archsim.memory.accumulation_buffer import AccumulationBuffer
from archsim.core.config import config_from_dict
from archsim.memory.framebuffer import Box, Framebuffer
from archsim.core.stats import MemoryTraffic

FIXTURE = Path(__file__).parent / "data" / "mesa_accum_vectors.npz"
GROUPS = ("a", "b", "b2", "c", "d", "e", "f", "g")


def _load() -> dict[str, np.ndarray]:
    with np.load(FIXTURE, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


FX = _load()
OP_NAMES = [str(n) for n in FX["op_names"]]
NAMES = [str(n) for n in FX["names"]]
READS = FX["reads_planar"].transpose(0, 2, 3, 1)  # (n, H, W, RGBA), row 0 = bottom


def _group(name: str) -> str:
    return name.split("_", 1)[0]


def _describe(code: int, args: np.ndarray) -> str:
    name = OP_NAMES[code]
    if name in ("clearaccum", "colormask", "scissor"):
        return f"{name}({', '.join(f'{float(a):.9g}' for a in args)})"
    if name in ("ACCUM", "LOAD", "ADD", "MULT", "RETURN"):
        return f"accum {name} {float(args[0]):.9g}"
    return name


def _replay(j: int) -> list[str]:
    """Run experiment j through archsim; one message per read that differs from Mesa's."""
    W, H = int(FX["W"]), int(FX["H"])
    cfg = config_from_dict({"accum": {"preset": "gl-mesa"}, "framebuffer": {"double_buffered": False}})
    traffic = MemoryTraffic()
    fb = Framebuffer(cfg.framebuffer, W, H, traffic)
    acc = AccumulationBuffer(cfg.accum, W, H, traffic)
    colour = fb.colour["front"]
    mask = (True, True, True, True)
    scissor: Box | None = None
    clear_value = (0.0, 0.0, 0.0, 0.0)
    history: list[str] = []
    failures: list[str] = []
    lo, hi = FX["op_start"][j], FX["op_start"][j + 1]
    for code, args in zip(FX["op_code"][lo:hi], FX["op_args"][lo:hi]):
        op = OP_NAMES[code]
        history.append(_describe(code, args))
        box = fb.window if scissor is None else scissor.clip(fb.window)
        v = float(np.float32(args[0]))  # Mesa got every value as a GLfloat
        if op == "draw":
            colour[...] = FX["images"][int(args[0])]  # whole window, full mask, no scissor (checked when built)
        elif op == "clearaccum":
            clear_value = tuple(float(np.float32(a)) for a in args)  # acc.clear clamps, as glClearAccum does
        elif op == "clear":
            acc.clear(box, clear_value)
        elif op == "ACCUM":
            acc.accumulate(box, fb.read_pixels("front", box), v)
        elif op == "LOAD":
            acc.load(box, fb.read_pixels("front", box), v)
        elif op == "ADD":
            acc.add(box, v)
        elif op == "MULT":
            acc.mult(box, v)
        elif op == "RETURN":
            out = acc.return_(box, v)
            fb.write_pixels("front", box, out, mask, "return_pixels")
        elif op == "read":
            r = int(args[0])
            mesa = READS[r]
            diff = np.argwhere(mesa != colour)
            if len(diff):
                row, col, ch = (int(i) for i in diff[0])
                failures.append(
                    f"{NAMES[j]}: read {r - FX['read_start'][j]} (op {len(history) - 1}, after "
                    f"{' ; '.join(history[-3:-1])}): {len(diff)} of {mesa.size} bytes differ; first at "
                    f"row {row}, col {col}, channel {'RGBA'[ch]}: mesa {mesa[row, col, ch]}, "
                    f"archsim {colour[row, col, ch]}")
        elif op == "colormask":
            mask = tuple(bool(a) for a in args)
        elif op == "scissor":
            x, y, w, h = (int(a) for a in args)
            scissor = Box(x, y, x + w, y + h)
        elif op == "noscissor":
            scissor = None
        elif op in ("getclear", "enable", "disable"):
            pass  # no state query in archsim; DITHER / BLEND do not affect glAccum
        else:  # pragma: no cover - the fixture's op_names and this dispatch must agree
            raise AssertionError(op)
    return failures


@pytest.mark.parametrize("group", GROUPS)
def test_replay_matches_mesa(group):
    experiments = [j for j, n in enumerate(NAMES) if _group(n) == group]
    assert experiments
    failures = [msg for j in experiments for msg in _replay(j)]
    n_reads = sum(int(FX["read_start"][j + 1] - FX["read_start"][j]) for j in experiments)
    assert not failures, (f"{len(failures)} of {n_reads} reads in group {group}_* differ from Mesa:\n"
                          + "\n".join(failures[:20]))


def test_fixture_loads_and_covers_every_group():
    fx = _load()  # allow_pickle=False: no object arrays
    assert all(a.dtype != object for a in fx.values())
    names = [str(n) for n in fx["names"]]
    counts = {g: sum(_group(n) == g for n in names) for g in GROUPS}
    assert set(_group(n) for n in names) == set(GROUPS)
    assert all(counts[g] > 0 for g in GROUPS), counts
    assert 50 <= counts["g"] <= 70, counts
    n_exp = len(names)
    assert fx["op_start"].shape == fx["read_start"].shape == (n_exp + 1,)
    assert fx["op_start"][-1] == len(fx["op_code"]) == len(fx["op_args"])
    assert fx["read_start"][-1] == len(fx["reads_planar"]) == len(fx["read_op"])
    read = OP_NAMES.index("read")
    assert np.array_equal(np.flatnonzero(fx["op_code"] == read), fx["read_op"])
    H, W = int(fx["H"]), int(fx["W"])
    assert fx["images"].shape[1:] == (H, W, 4) and fx["images"].dtype == np.uint8
    assert fx["reads_planar"].shape[1:] == (4, H, W) and fx["reads_planar"].dtype == np.uint8
    # Every channel of the readbacks takes every value 0..255.
    for ch in range(4):
        assert len(np.unique(fx["reads_planar"][:, ch])) == 256
    prov = json.loads(str(fx["provenance"]))
    assert prov["mesa_version"] == "22.3.6 (Debian libosmesa6 22.3.6-1+deb12u2)"
    assert prov["drivers"] == ["llvmpipe", "softpipe"] and prov["drivers_identical"]
    assert prov["date"] == "2026-12-13"
