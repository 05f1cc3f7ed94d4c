"""Make traces/accum-demo.jsonl, the quickstart trace: python traces/make_accum_demo.py

A 256x256 test card is drawn 16 times, each time shifted by one step of a 4x4 grid of whole-pixel
offsets, and accumulated with weight 1; RETURN with scale 1/16 gives the card box-filtered over 4x4
pixels (the accumulation of section 3.3 of the paper, with pixel rectangles standing in for the
raster pipeline). A second frame shows the moving box average of section 4.1: the oldest frame is
subtracted (weight -1) and a new one added. Deterministic: no randomness.
"""

from pathlib import Path

import numpy as np

from archsim.core.trace import TraceWriter

SIZE = 256


def test_card() -> np.ndarray:
    y, x = np.mgrid[0:SIZE, 0:SIZE]
    img = np.zeros((SIZE, SIZE, 4), np.uint8)
    checker = ((x // 32 + y // 32) % 2).astype(bool)
    img[..., 0] = np.where(checker, 230, 20)
    img[..., 1] = (x * 255 // (SIZE - 1)).astype(np.uint8)
    img[..., 2] = (y * 255 // (SIZE - 1)).astype(np.uint8)
    ring = np.abs(np.hypot(x - 128, y - 128) - 80) < 3
    img[ring] = (255, 255, 255, 255)
    img[..., 3] = 255
    return img


def main(path: Path = Path(__file__).with_name("accum-demo.jsonl")) -> None:
    card = test_card()
    offsets = [(dx, dy) for dy in range(4) for dx in range(4)]
    with TraceWriter(path, (SIZE, SIZE), description="16-pass box filter of a test card, then one step of a "
                     "moving box average; pixel rectangles only") as w:
        w.cmd("viewport", 0, 0, SIZE, SIZE)
        w.cmd("clear_color", 0.0, 0.0, 0.0, 1.0)
        w.cmd("clear_accum", 0.0, 0.0, 0.0, 0.0)
        w.cmd("clear", ["color", "accum"])
        for dx, dy in offsets:
            w.cmd("clear", ["color"])
            w.cmd("draw_pixels", dx, dy, card)
            w.cmd("accum", "accumulate", 1.0)
        w.cmd("accum", "return", 1.0 / len(offsets))
        w.cmd("swap")
        # moving box average: drop the oldest offset, add the next one
        w.cmd("clear", ["color"])
        w.cmd("draw_pixels", *offsets[0], card)
        w.cmd("accum", "accumulate", -1.0)
        w.cmd("clear", ["color"])
        w.cmd("draw_pixels", 4, 0, card)
        w.cmd("accum", "accumulate", 1.0)
        w.cmd("accum", "return", 1.0 / len(offsets))
        w.cmd("swap")


if __name__ == "__main__":
    main()
