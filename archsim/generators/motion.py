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

from pathlib import Path

import numpy as np

from archsim.generators import GeneratorError, check_int, check_positive
from archsim.generators import scenes as S
from archsim.generators.antialias import accum_config, accumulate_passes, begin_trace, check_size, draw, equal_weights
from archsim.core.trace import TraceWriter

SHUTTERS = ("regular", "jittered")


def _finite(what: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise GeneratorError(f"{what} must be a number, got {value!r}") from None
    if not np.isfinite(v) or isinstance(value, bool):
        raise GeneratorError(f"{what} must be a finite number, got {value!r}")
    return v


def motion_parts(square: float = 0.25) -> tuple[S.Scene, S.Scene]:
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


def shutter_times(frames: int, shutter: str = "regular", seed: int = 0) -> np.ndarray:
    """Times in the shutter interval [-1/2, 1/2): regular, (k + 1/2) / N - 1/2; jittered, one uniform
    time in each of the N equal sub-intervals (numpy's default Generator seeded with seed)."""
    frames = check_int("frames", frames, 1, 4096)
    if shutter not in SHUTTERS:
        raise GeneratorError(f"unknown shutter sampling {shutter!r}; known: {', '.join(SHUTTERS)}")
    k = np.arange(frames, dtype=np.float64)
    u = np.full(frames, 0.5) if shutter == "regular" else np.random.default_rng(check_int("seed", seed, 0)).random(frames)
    return (k + u) / frames - 0.5


def write_motion_blur(path, frames: int = 23, travel: float = 0.25, size: int = 256, square: float = 0.25,
                      shutter: str = "regular", seed: int = 0, accum: str = "vgx") -> dict:
    """Write a motion-blur trace (see the module docstring); returns the header's meta.

    frames: passes accumulated (Figure 7: 23). travel: how far the square moves while the shutter
    is open, in window widths (0: a static scene). square: the square's size, window widths.
    shutter: regular or jittered times; seed: the jitter's. accum: the preset the weights suit.
    """
    frames = check_int("frames", frames, 1, 4096)
    seed = check_int("seed", seed, 0)
    size = check_size(size)
    travel = _finite("travel", travel)
    check_positive("square", square)
    cfg = accum_config(accum)
    parts = motion_parts(square)
    times = shutter_times(frames, shutter, seed)
    xs = times * travel * eye_units_per_window(parts)
    weights, scale, rule = equal_weights(frames, cfg)
    meta = {"technique": "motion-blur", "frames": frames, "travel": travel, "square": square, "size": size,
            "shutter": shutter, "seed": seed, "accum_preset": accum, "times": [float(t) for t in times],
            "offsets_x": [float(x) for x in xs], "weights": weights, "return_scale": scale, "weight_rule": rule}
    desc = f"motion blur: a square moving {travel} window widths, {frames} {shutter} passes accumulated"
    with TraceWriter(Path(path), (size, size), description=desc, meta=meta) as w:
        begin_trace(w, parts[1], size)
        accumulate_passes(w, weights, scale, lambda k: draw_frame(w, parts, xs[k]))
    return meta


def frame_position(i: int, speed: float, parts) -> float:
    """x of the moving square in frame i of the moving average: speed window widths per frame."""
    return i * speed * eye_units_per_window(parts)


def write_moving_average(path, window: int = 8, steps: int = 4, speed: float = 0.02, size: int = 256,
                         square: float = 0.25, start: float = -0.25, accum: str = "vgx") -> dict:
    """Write section 4.1's moving box average; returns the header's meta.

    window: N, the frames averaged. steps: K, how many times the window advances by one frame after
    the first N frames (K + 1 displayed images). speed: window widths the square moves per frame;
    start: its x in frame 0, window widths. Frame i is draw_frame at x = start + i * speed window
    widths; after step s the buffer holds frames s .. s + N - 1.
    """
    window = check_int("window", window, 1, 4096)
    steps = check_int("steps", steps, 0, 4096)
    size = check_size(size)
    speed, start = _finite("speed", speed), _finite("start", start)
    check_positive("square", square)
    cfg = accum_config(accum)
    parts = motion_parts(square)
    weights, scale, rule = equal_weights(window, cfg)
    weight = weights[0]
    width = eye_units_per_window(parts)

    def x_of(i):
        return start * width + frame_position(i, speed, parts)

    schedule = []  # (frame, weight) in drawing order
    meta = {"technique": "moving-average", "window": window, "steps": steps, "speed": speed, "start": start,
            "square": square, "size": size, "accum_preset": accum, "weight": weight, "return_scale": scale,
            "weight_rule": rule, "displayed": steps + 1}
    desc = f"moving box average: window {window} frames, {steps} steps, one image per two frames drawn"
    with TraceWriter(Path(path), (size, size), description=desc, meta=meta) as w:
        begin_trace(w, parts[1], size)
        w.cmd("clear_accum", 0.0, 0.0, 0.0, 0.0)
        w.cmd("clear", ["accum"])
        for i in range(window):
            draw_frame(w, parts, x_of(i))
            w.cmd("accum", "accumulate", weight)
            schedule.append([i, weight])
        w.cmd("accum", "return", scale)
        w.cmd("swap")
        for s in range(1, steps + 1):
            oldest, newest = s - 1, s - 1 + window  # oldest: drawn window - 1 frames before frame s + window - 2
            draw_frame(w, parts, x_of(oldest))
            w.cmd("accum", "accumulate", -weight)
            draw_frame(w, parts, x_of(newest))
            w.cmd("accum", "accumulate", weight)
            schedule += [[oldest, -weight], [newest, weight]]
            w.cmd("accum", "return", scale)
            w.cmd("swap")
        meta["schedule"] = schedule
        w.meta = dict(meta)
    return meta


def write_window_sum(path, first: int, window: int, speed: float = 0.02, size: int = 256, square: float = 0.25,
                     start: float = -0.25, accum: str = "vgx") -> dict:
    """A fresh accumulation of frames first .. first + window - 1 of write_moving_average's sequence
    (same frames, same weight and return), returned and swapped: the reference the moving average
    must equal bit for bit after `first` steps."""
    first, window = check_int("first", first, 0), check_int("window", window, 1, 4096)
    size = check_size(size)
    parts = motion_parts(square)
    weights, scale, _ = equal_weights(window, accum_config(accum))
    width = eye_units_per_window(parts)
    meta = {"technique": "window-sum", "first": first, "window": window}
    with TraceWriter(Path(path), (size, size), description="fresh sum of a window of frames", meta=meta) as w:
        begin_trace(w, parts[1], size)
        w.cmd("clear_accum", 0.0, 0.0, 0.0, 0.0)
        w.cmd("clear", ["accum"])
        for i in range(first, first + window):
            draw_frame(w, parts, start * width + frame_position(i, speed, parts))
            w.cmd("accum", "accumulate", weights[0])
        w.cmd("accum", "return", scale)
        w.cmd("swap")
    return meta
