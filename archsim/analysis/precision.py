"""The accumulation buffer's precision: error against passes for every format and weight idiom.

`python -m archsim.analysis.precision -o reports/precision` writes the study (index.html, report.md,
the plots, results.json). It drives the accumulation buffer model (archsim.memory.accumulation_buffer,
the unit being studied) directly: each pass's image is handed to AccumulationBuffer.accumulate as the
read buffer would be, and RETURN gives the 8-bit result. No geometry is drawn: the buffer's arithmetic
sees only the bytes of each pass, so what a whole-machine run adds is the rendering, which the pass
images stand in for, at a thousandth of the cost (the same operations the machine calls).

Formats (archsim.core.config.ACCUM_PRESETS): vgx (signed 16 bits, the buffer counts colour LSBs),
paper (unsigned 16), gl-mesa (Mesa's RGBA_SNORM16 and float32 code), and re-12 and re-24 (the VGX's
conventions at 12 and 24 bits per component; estimates, in the spirit of RealityEngine).

Weight idioms, for n passes of equal weight:
- "1/n": ACCUMULATE each pass at weight 1/n, RETURN at 1 (the buffer holds the mean);
- "1, return 1/n": ACCUMULATE at 1, RETURN at 1/n (the buffer holds the sum; it overflows once n
  frames of white exceed the format's range);
- "paper's remedy": as "1, return 1/n" while n frames of white fit, else the weight below 1 the
  paper's section 6 suggests "to avoid overflow" (the generators' equal_weights: the largest weight
  near fit/n whose n rounded white operands fit, RETURN scaled so white returns as white).

Scenes. Each pixel has a true value v (levels 0..255) and its n passes are 8-bit images whose mean
tends to v, as an antialiasing pass's coverage does: pass k of pixel p is hi if frac(k g + o_p) < f_p
else lo (g the golden ratio's fraction, o_p a per-pixel offset: a low-discrepancy sequence, so the
mean of n passes is within about log(n)/n of v, and a perfect buffer's error falls as fast as that).
"white": lo 0, hi 255, v = 255 f_p with f_p uniform, plus a tenth of the pixels full white (f = 1,
the overflow case); "dark": v uniform in [0, 16), each pass floor(v) or floor(v) + 1. The error is
the rms over pixels and RGB of RETURN's byte minus v, in levels; "ideal" is the mean of the same
passes computed exactly and rounded to 8 bits (what no format can beat). Overflow: the first n at
which the buffer counted a component outside its range. "Stops improving": the n of the smallest
error; beyond it more passes make the image no better.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMATS = ("vgx", "paper", "gl-mesa", "re-12", "re-24")
ESTIMATED = {"re-12", "re-24"}
IDIOMS = ("1/n", "1, return 1/n", "paper's remedy")
SCENES = ("white", "dark")
IDIOM_TITLES = {"1/n": "weight 1/n, return 1", "1, return 1/n": "weight 1, return 1/n",
                "paper's remedy": "weight 1, below 1 past overflow (paper)"}
PASSES = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 129, 192, 256, 257, 384, 512, 768, 1024)
SIZE = 32  # pixels a side: 1024 pixels, 3072 components per point
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def accum_config(fmt: str):
    from archsim.core.config import ACCUM_PRESETS, AccumConfig

    return AccumConfig(preset=fmt, **ACCUM_PRESETS[fmt]) if fmt in ACCUM_PRESETS else None


def scene(name: str, size: int = SIZE, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(truth v, lo, hi, fraction f, offset o) per pixel as (size, size) arrays (module docstring)."""
    rng = np.random.default_rng([seed, SCENES.index(name)])
    o = rng.random((size, size))
    if name == "white":
        f = rng.random((size, size))
        f[rng.random((size, size)) < 0.1] = 1.0
        lo, hi = np.zeros((size, size)), np.full((size, size), 255.0)
    elif name == "dark":
        v = 16.0 * rng.random((size, size))
        lo = np.floor(v)
        f, hi = v - lo, lo + 1.0
    else:
        raise ValueError(f"unknown scene {name!r}; known: {', '.join(SCENES)}")
    return lo + f * (hi - lo), lo, hi, f, o


def pass_image(lo, hi, f, o, k: int) -> np.ndarray:
    """Pass k's RGBA8 image: hi where frac(k g + o) < f, else lo; grey (R = G = B), alpha 255."""
    c = np.where(np.mod(k * GOLDEN + o, 1.0) < f, hi, lo).astype(np.uint8)
    return np.dstack([c, c, c, np.full(c.shape, 255, np.uint8)])


def weights(idiom: str, n: int, cfg) -> tuple[float, float]:
    """(per-pass weight, return scale) of an idiom for n passes on this format."""
    if idiom == "1/n":
        return 1.0 / n, 1.0
    if idiom == "1, return 1/n":
        return 1.0, 1.0 / n
    if idiom == "paper's remedy":
        from archsim.generators.antialias import equal_weights

        w, scale, _ = equal_weights(n, cfg)
        return float(w[0]), float(scale)
    raise ValueError(f"unknown idiom {idiom!r}; known: {', '.join(IDIOMS)}")


@dataclass
class Run:
    rmse: float
    max_error: float
    overflowed: bool
    weight: float
    scale: float


def curve(fmt: str, idiom: str, scene_name: str, passes=PASSES, size: int = SIZE, seed: int = 0) -> list[Run]:
    """For each n of passes: n passes of the scene accumulated on the format with the idiom's weights
    for n, then RETURN. The n that share a weight share one accumulation, returned at each of them
    (RETURN reads the buffer and changes nothing)."""
    from archsim.core.stats import MemoryTraffic
    from archsim.memory.accumulation_buffer import AccumulationBuffer
    from archsim.memory.framebuffer import Box

    cfg = accum_config(fmt)
    v, lo, hi, f, o = scene(scene_name, size, seed)
    box = Box(0, 0, size, size)
    plan = {n: weights(idiom, n, cfg) for n in passes}
    out: dict[int, Run] = {}
    for w in dict.fromkeys(w for w, _ in plan.values()):
        wanted = sorted(n for n, (wn, _) in plan.items() if wn == w)
        buf = AccumulationBuffer(cfg, size, size, MemoryTraffic())
        buf.clear(box, (0.0, 0.0, 0.0, 0.0))
        done = 0
        for n in wanted:
            for k in range(done, n):
                buf.accumulate(box, pass_image(lo, hi, f, o, k), w)
            done = n
            scale = plan[n][1]
            d = buf.return_(box, scale)[..., :3].astype(np.float64) - v[..., None]
            out[n] = Run(math.sqrt(float(np.mean(d * d))), float(np.abs(d).max()), buf.work.overflow_components > 0,
                         w, scale)
    return [out[n] for n in passes]


def run(fmt: str, idiom: str, scene_name: str, n: int, size: int = SIZE, seed: int = 0) -> Run:
    """n passes of the scene accumulated on the format with the idiom's weights, then RETURN."""
    return curve(fmt, idiom, scene_name, (n,), size, seed)[0]


def ideal(scene_name: str, n: int, size: int = SIZE, seed: int = 0) -> float:
    """The rms error of the exact mean of the same n passes rounded to 8 bits: no format does better."""
    v, lo, hi, f, o = scene(scene_name, size, seed)
    total = np.zeros((size, size))
    for k in range(n):
        total += pass_image(lo, hi, f, o, k)[..., 0]
    d = np.floor(total / n + 0.5) - v
    return math.sqrt(float(np.mean(d * d)))


def study(formats=FORMATS, idioms=IDIOMS, scenes=SCENES, passes=PASSES, size: int = SIZE) -> dict:
    """Every (format, idiom, scene, n): its Run as a dict; and the ideal per (scene, n)."""
    out = {"size": size, "passes": list(passes), "formats": list(formats), "idioms": list(idioms),
           "scenes": list(scenes), "ideal": {sc: [ideal(sc, n, size) for n in passes] for sc in scenes}, "runs": {}}
    for fmt in formats:
        for idiom in idioms:
            for sc in scenes:
                out["runs"][f"{fmt}|{idiom}|{sc}"] = [r.__dict__ for r in curve(fmt, idiom, sc, passes, size)]
    return out


def findings(doc: dict) -> dict:
    """Per (format, idiom, scene): the first n that overflowed, the n of the smallest error (where the
    format stops improving), that error, and the error at the largest n."""
    passes = doc["passes"]
    out = {}
    for key, runs in doc["runs"].items():
        errs = [r["rmse"] for r in runs]
        best = int(np.argmin(errs))
        over = next((n for n, r in zip(passes, runs) if r["overflowed"]), None)
        out[key] = {"overflow_at": over, "best_n": passes[best], "best_rmse": errs[best], "last_rmse": errs[-1],
                    "last_n": passes[-1]}
    return out


# ------------------------------------------------------------------------------ the report

STYLES = {"vgx": ("tab:blue", "o", "-"), "paper": ("tab:orange", "s", "--"), "gl-mesa": ("tab:green", "^", "-."),
          "re-12": ("tab:red", "v", ":"), "re-24": ("tab:purple", "D", (0, (5, 1, 1, 1)))}


def figures(doc: dict, found: dict):
    from archsim.analysis.report import _figure, plain_log_axis

    out = []
    passes = doc["passes"]
    for sc in doc["scenes"]:
        fig = _figure(13, 4.4)
        for i, idiom in enumerate(doc["idioms"]):
            ax = fig.add_subplot(1, len(doc["idioms"]), i + 1)
            ax.loglog(passes, doc["ideal"][sc], color="k", lw=1, label="ideal (exact mean, 8-bit)")
            for fmt in doc["formats"]:
                colour, marker, style = STYLES[fmt]
                runs = doc["runs"][f"{fmt}|{idiom}|{sc}"]
                errs = [max(r["rmse"], 1e-3) for r in runs]
                ax.loglog(passes, errs, color=colour, marker=marker, ls=style, ms=4, lw=1.2,
                          label=fmt + (" (estimate)" if fmt in ESTIMATED else ""))
                f = found[f"{fmt}|{idiom}|{sc}"]
                if f["overflow_at"] is not None:
                    k = passes.index(f["overflow_at"])
                    ax.plot([passes[k]], [errs[k]], marker="X", ms=11, color=colour, mec="k", ls="none")
                k = passes.index(f["best_n"])
                ax.plot([passes[k]], [errs[k]], marker="*", ms=13, color=colour, mec="k", ls="none")
            plain_log_axis(ax.xaxis)
            plain_log_axis(ax.yaxis)
            ax.set_xlabel("passes n")
            ax.set_ylabel("rms error (8-bit levels)")
            ax.set_title(f"{sc} scene: {IDIOM_TITLES[idiom]}", fontsize=9)
            if i == 0:
                ax.legend(fontsize=7)
        fig.tight_layout()
        out.append((fig, f"The {sc} scene: rms error of RETURN's bytes against the true value, against passes, for "
                    f"each format and weight idiom; X marks the first overflow, a star the smallest error (beyond "
                    f"it the format stops improving); the black line is the exact mean of the same passes "
                    f"rounded to 8 bits. {doc['size']}x{doc['size']} pixels, the accumulation buffer model "
                    f"driven directly (archsim.analysis.precision)."))
    return out


def headline(doc: dict, found: dict) -> tuple[list[str], list[list[str]]]:
    """The report's opening table, computed from doc: per format what fits, where the sum overflows,
    and what each idiom gives at the largest n; then the paper's claim, answered."""
    from archsim.generators.antialias import frames_that_fit

    last = doc["passes"][-1]
    at = lambda key: found[key]["last_rmse"]  # noqa: E731
    head = ["format", "frames of white that fit at weight 1", "weight 1, return 1/n: first n run that overflowed",
            f"weight 1/n at n = {last}: white / dark rms", f"paper's remedy at n = {last}: white / dark rms",
            "paper's remedy stops improving (dark) at n"]
    rows = []
    for fmt in doc["formats"]:
        f = found[f"{fmt}|1, return 1/n|white"]
        rows.append([fmt + (" (estimate)" if fmt in ESTIMATED else ""), str(frames_that_fit(accum_config(fmt))),
                     "none" if f["overflow_at"] is None else f"n = {f['overflow_at']}",
                     f"{at(f'{fmt}|1/n|white'):.2f} / {at(f'{fmt}|1/n|dark'):.2f}",
                     f"{at(f'{fmt}|paper' + chr(39) + 's remedy|white'):.2f} / "
                     f"{at(f'{fmt}|paper' + chr(39) + 's remedy|dark'):.2f}",
                     str(found[f"{fmt}|paper's remedy|dark"]["best_n"])])
    rows.append(["ideal (the exact mean of the passes, rounded to 8 bits)", "", "",
                 f"{doc['ideal']['white'][-1]:.2f} / {doc['ideal']['dark'][-1]:.2f}",
                 f"{doc['ideal']['white'][-1]:.2f} / {doc['ideal']['dark'][-1]:.2f}", ""])
    return head, rows


def claim(doc: dict, found: dict) -> str:
    """The paper's section 6 claim tested on its own format: a sentence with the figures."""
    last = doc["passes"][-1]
    white, dark = found["paper|paper's remedy|white"], found["paper|paper's remedy|dark"]
    iw, idk = doc["ideal"]["white"][-1], doc["ideal"]["dark"][-1]
    holds = white["last_rmse"] <= 1.5 * iw and dark["last_rmse"] <= 1.5 * idk
    return (f"The paper's claim (section 6: \"there is no practical limit to the image quality ... If more than 256 "
            f"samples are desired, a weight less than 1.0 can be used to avoid overflow\") {'holds' if holds else 'does not hold'} "
            f"on its own format (unsigned 16 bits): the weight below 1 does avoid the overflow, and on the white scene the "
            f"error at n = {last} is {white['last_rmse']:.2f} levels against the ideal {iw:.2f}; but each pass's product "
            f"is rounded to the buffer's LSB, one colour level, so dim colours lose their share: on the dark scene the "
            f"error stops improving at n = {dark['best_n']} ({dark['best_rmse']:.2f} levels) and is {dark['last_rmse']:.2f} "
            f"at n = {last}, against the ideal {idk:.2f}. The limit is the rounding of the weight's product with the "
            f"colour to whole levels, not the sum: a wider sum at weight 1 removes it (re-24: "
            f"{found['re-24|1, return 1/n|dark']['last_rmse']:.2f} levels dark at n = {last}), as would fraction bits "
            f"below the colour LSB (accum.colour_frac_bits, 0 in the VGX and paper formats).")


def write(out: Path, doc: dict | None = None) -> Path:
    from archsim.analysis.report import HEADLINE, write_page
    from archsim.core.outputs import write_text

    doc = doc or study()
    found = findings(doc)
    table_rows = []
    for key, f in found.items():
        fmt, idiom, sc = key.split("|")
        table_rows.append([fmt + (" (estimate)" if fmt in ESTIMATED else ""), idiom, sc,
                           "" if f["overflow_at"] is None else str(f["overflow_at"]), str(f["best_n"]),
                           f"{f['best_rmse']:.3f}", f"{f['last_rmse']:.3f}"])
    head, rows = headline(doc, found)
    blocks = [("table", HEADLINE[0], head, rows, claim(doc, found)),
              ("figures", "Error against passes", figures(doc, found)),
              ("table", "Every format, idiom and scene", ["format", "idiom", "scene", "first overflow at n",
                                                          "smallest error at n", "smallest rms",
                                                          f"rms at n = {doc['passes'][-1]}"], table_rows, "")]
    intro = __doc__.split("\n\n", 1)[1].split("\n\nFormats")[0].replace("\n", " ")
    page = write_page(Path(out), "The accumulation buffer's precision", intro, blocks)
    write_text(Path(out) / "results.json", json.dumps({**doc, "findings": found}, indent=1) + "\n")
    return page


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--out", default="reports/precision")
    p.add_argument("--from-results", action="store_true",
                   help="rewrite the page from OUT/results.json without measuring again")
    args = p.parse_args(argv)
    doc = None
    if args.from_results:
        doc = json.loads((Path(args.out) / "results.json").read_text())
        doc.pop("findings", None)
    print(f"precision: {write(Path(args.out), doc) / 'report.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
