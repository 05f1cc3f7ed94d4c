"""Motion blur by accumulation (section 4.1) as trace generators.

write_motion_blur(): the scene of scenes.motion_square() with its square moving along x while the
shutter is open; `frames` passes (Figure 7: 23), each drawn at one time in the shutter interval and
accumulated with equal weight, one returned image. Equal weights follow section 3.3's recipe, as
antialias.equal_weights: weight 1 and RETURN 1/N while N frames of white fit the buffer (N <= 128
for vgx), else weight 128/N and RETURN 1/128.

Exactness (vgx preset): at weight 1 a colour byte c enters the buffer as exactly c, so N passes of a
static image sum to exactly N c; RETURN with 1/N holds S = round(2**16 / N) (16 fraction bits) and
writes round(N c S / 2**16) = round(c + N c e / 2**16) with |e| = |S - 2**16 / N| <= 1/2, and
N c |e| / 2**16 <= 128 * 255 / 2 / 65536 < 1/4 for N <= 128: the result is c, bit for bit. So a scene
that does not move is unchanged by motion blur for every N <= 128 (tests/generators/test_generators.py). With
N > 128 the weight is 128/N (antialias.equal_weights), each pass's operand round(c W / 2**16) is
rounded to whole LSBs, and exactness is no longer guaranteed (the motion scene still comes back
exact at N = 129) (weight 1/N and RETURN
1 would be far worse: at N = 129 every colour below 65 would add nothing).

write_moving_average(): section 4.1's moving box average ("filtering by repeated integration"):
accumulate the first `window` frames (weight 1), return and swap; then per step redraw the oldest
frame of the window (drawn window - 1 frames before the newest) and accumulate it with weight -1,
draw the next frame and accumulate it with +1, return and swap: one displayed image for every two
frames drawn. The buffer then holds the sum of the last `window` frames exactly: the operands at +1
and -1 are exact integers (and with N > 128, at +-128/N, they cancel exactly because the vgx rounding
is symmetric, nearest with ties away from zero).

draw_frame(w, parts, x) is the one frame function both use (and the tests, to build reference
traces): clear colour and depth, draw the static part, draw the moving part translated by x.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from archsim.generators import GeneratorError, check_int
from archsim.generators import options as O
from archsim.generators import scenes as S
from archsim.generators.antialias import (accum_config, accumulate_passes, begin_trace, draw,
                                          equal_weights, write_passes)
from archsim.core.trace import TraceWriter

SHUTTERS = ("regular", "jittered")


def _square(doc: str = "the moving square's size"):
    return O.option(0.25, "window widths", doc, above=0)


@dataclass(frozen=True)
class MotionBlurOptions(O.Common):
    """The options of write_motion_blur and `archsim generate motion-blur`."""

    frames: int = O.passes(23, "passes accumulated over the shutter (Figure 7: 23)")
    travel: float = O.option(0.25, "window widths", "distance the square moves while the shutter is open; "
                             "0: static")
    square: float = _square()
    shutter: str = O.option("regular", "-", "pass times: regular, evenly spaced; jittered, one random time in "
                            "each of the frames' equal slices", choices=SHUTTERS)
    seed: int = O.seed("seed of the shutter jitter")


@dataclass(frozen=True)
class MovingAverageOptions(O.Common):
    """The options of write_moving_average and `archsim generate moving-average`."""

    window: int = O.passes(8, "N, frames in the moving box average")
    steps: int = O.option(4, "steps", "K, advances of the window after the first N frames; K + 1 images are "
                          "displayed", min=0, max=O.MAX_PASSES)
    speed: float = O.option(0.02, "window widths", "how far the square moves per frame")
    start: float = O.option(-0.25, "window widths", "x of the square in frame 0")
    square: float = _square()


def motion_parts(square: float) -> tuple[S.Scene, S.Scene]:
    """(static, moving) parts of the motion scene (scenes.motion_square)."""
    return S.motion_square(square)


def eye_units_per_window(parts) -> float:
    """Eye units across the window at the moving square's depth."""
    return S.window_width_at(parts[1], S.MOTION_DEPTH)


def draw_frame(w: TraceWriter, parts, x: float) -> None:
    """One frame: clear colour and depth, the static part, the moving part translated by x eye units."""
    static, moving = parts
    w.cmd("clear", ["color", "depth"])
    draw(w, static)
    w.cmd("push_matrix")
    w.cmd("translate", float(x), 0.0, 0.0)
    draw(w, moving)
    w.cmd("pop_matrix")


def shutter_times(frames: int, shutter: str, seed: int = 0) -> np.ndarray:
    """Times in the shutter interval [-1/2, 1/2): regular, (k + 1/2) / N - 1/2; jittered, one uniform
    time in each of the N equal sub-intervals (numpy's default Generator seeded with seed)."""
    frames = check_int("frames", frames, 1, O.MAX_PASSES)
    if shutter not in SHUTTERS:
        raise GeneratorError(f"unknown shutter sampling {shutter!r}; known: {', '.join(SHUTTERS)}")
    k = np.arange(frames, dtype=np.float64)
    u = np.full(frames, 0.5) if shutter == "regular" else np.random.default_rng(check_int("seed", seed, 0)).random(frames)
    return (k + u) / frames - 0.5


def write_motion_blur(path, **options) -> dict:
    """Write a motion-blur trace (see the module docstring); returns the header's meta.

    options: MotionBlurOptions by name (frames, travel, square, shutter, seed, size, accum), whose
    declarations give each one's default and range.
    """
    o = MotionBlurOptions(**options)
    cfg = accum_config(o.accum)
    parts = motion_parts(o.square)
    times = shutter_times(o.frames, o.shutter, o.seed)
    xs = times * o.travel * eye_units_per_window(parts)
    weights, scale, rule = equal_weights(o.frames, cfg)
    meta = {"technique": "motion-blur", "frames": o.frames, "travel": o.travel, "square": o.square, "size": o.size,
            "shutter": o.shutter, "seed": o.seed, "accum_preset": o.accum, "times": [float(t) for t in times],
            "offsets_x": [float(x) for x in xs], "weights": weights, "return_scale": scale, "weight_rule": rule}
    desc = f"motion blur: a square moving {o.travel} window widths, {o.frames} {o.shutter} passes accumulated"
    return write_passes(path, o.size, desc, meta, lambda w: begin_trace(w, parts[1], o.size), weights, scale,
                        lambda w, k: draw_frame(w, parts, xs[k]))


def frame_position(i: int, speed: float, parts) -> float:
    """x of the moving square in frame i of the moving average: speed window widths per frame."""
    return i * speed * eye_units_per_window(parts)


def write_moving_average(path, **options) -> dict:
    """Write section 4.1's moving box average; returns the header's meta.

    options: MovingAverageOptions by name (window, steps, speed, start, square, size, accum), whose
    declarations give each one's default and range. window: N, the frames averaged. steps: K, how
    many times the window advances by one frame after the first N frames (K + 1 displayed images).
    Frame i is draw_frame at x = start + i * speed window widths; after step s the buffer holds
    frames s .. s + N - 1.
    """
    o = MovingAverageOptions(**options)
    window = o.window
    parts = motion_parts(o.square)
    weights, scale, rule = equal_weights(window, accum_config(o.accum))
    weight = weights[0]
    width = eye_units_per_window(parts)

    def x_of(i):
        return o.start * width + frame_position(i, o.speed, parts)

    # (frame, weight) in drawing order, one list per displayed image: the first N frames at +weight;
    # then per step the oldest frame of the window (drawn window - 1 frames before the newest) at
    # -weight and the next one at +weight, added to what the buffer holds
    images = [[(i, weight) for i in range(window)]]
    images += [[(s - 1, -weight), (s - 1 + window, weight)] for s in range(1, o.steps + 1)]
    meta = {"technique": "moving-average", "window": window, "steps": o.steps, "speed": o.speed, "start": o.start,
            "square": o.square, "size": o.size, "accum_preset": o.accum, "weight": weight, "return_scale": scale,
            "weight_rule": rule, "displayed": o.steps + 1,
            "schedule": [[i, wt] for image in images for i, wt in image]}
    desc = f"moving box average: window {window} frames, {o.steps} steps, one image per two frames drawn"
    with TraceWriter(Path(path), (o.size, o.size), description=desc, meta=meta) as w:
        begin_trace(w, parts[1], o.size)
        for n, image in enumerate(images):
            accumulate_passes(w, [wt for _, wt in image], scale,
                              lambda k, image=image: draw_frame(w, parts, x_of(image[k][0])), clear=n == 0)
    return meta


def write_window_sum(path, first: int, **options) -> dict:
    """A fresh accumulation of frames first .. first + window - 1 of write_moving_average's sequence
    with these options (MovingAverageOptions; steps is not used): the same frames, weight and return,
    returned and swapped: the reference the moving average must equal bit for bit after `first` steps."""
    first, o = check_int("first", first, 0), MovingAverageOptions(**options)
    parts = motion_parts(o.square)
    weights, scale, _ = equal_weights(o.window, accum_config(o.accum))
    width = eye_units_per_window(parts)
    meta = {"technique": "window-sum", "first": first, "window": o.window}
    with TraceWriter(Path(path), (o.size, o.size), description="fresh sum of a window of frames", meta=meta) as w:
        begin_trace(w, parts[1], o.size)
        accumulate_passes(w, weights, scale,
                          lambda k: draw_frame(w, parts, o.start * width + frame_position(first + k, o.speed, parts)))
    return meta


def blur_summary(meta: dict) -> str:
    """What a motion-blur trace holds, for `archsim generate`'s one line."""
    return f"{meta['frames']} passes, travel {meta['travel']}"


def average_summary(meta: dict) -> str:
    """What a moving-average trace holds, for `archsim generate`'s one line."""
    return f"window {meta['window']}, {meta['steps']} steps, {meta['displayed']} images"
