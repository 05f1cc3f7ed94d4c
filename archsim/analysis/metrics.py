"""Error metrics of an archsim image against a ground-truth Reference (archsim.analysis.reference).

All errors are in 8-bit levels (0..255), over the R, G and B components (alpha is not displayed and
not compared), with the reference scaled by 255 and NOT rounded: rounding to 8 bits is part of the
error of every archsim image, so even a perfect render has an rms error of about 0.29 levels (the
rms of a uniform rounding error, 1/sqrt(12)) wherever the true value is not a whole level.

errors() returns plain floats and ints (None where a metric is undefined), so the dict goes into
JSON as it is:
- rmse: sqrt(mean of squared differences) over every pixel and RGB component.
- psnr: 20 log10(255 / rmse) dB; None when rmse == 0 (infinite, which JSON cannot hold).
- max_error, mean_error: the largest and the mean absolute difference.
- edge_rmse, edge_pixels: rmse over the reference's edge pixels only (where antialiasing has work to
  do: the interior of a polygon is right at any sample count) and how many there are; edge_rmse is
  None when there are none. This is the error whose fall with the sample count the error-slope
  study fits.
- ssim: scikit-image's structural_similarity of the two 0..255 float RGB images (data_range 255,
  channel_axis the colour), None when scikit-image is not installed or the image is smaller than
  its 7 x 7 window.

error_map() is the per-pixel picture of the same: the mean absolute RGB difference, in levels.
Images are arrays as the framebuffer holds them (row 0 at the bottom), like the Reference's.
"""

from __future__ import annotations

import math

import numpy as np

from archsim.analysis.reference import Reference

SSIM_MIN_SIZE = 7  # structural_similarity's default window


def _rgb(rgba_uint8, ref: Reference) -> np.ndarray:
    """(h, w, 3) float64: the image's RGB in levels, checked against the reference's shape."""
    img = np.asarray(rgba_uint8)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ValueError(f"expected an (h, w, 3) or (h, w, 4) image, got shape {img.shape}")
    if img.dtype != np.uint8:
        raise ValueError(f"expected 8-bit colour (uint8), got {img.dtype}")
    if img.shape[:2] != ref.image.shape[:2]:
        raise ValueError(f"image is {img.shape[1]}x{img.shape[0]} pixels, the reference "
                         f"{ref.image.shape[1]}x{ref.image.shape[0]}")
    return img[..., :3].astype(np.float64)


def _ssim(a: np.ndarray, b: np.ndarray):
    try:
        from skimage.metrics import structural_similarity
    except ImportError:  # optional: the metric is reported as missing, not as an error
        return None
    if min(a.shape[:2]) < SSIM_MIN_SIZE:
        return None
    return float(structural_similarity(a, b, data_range=255.0, channel_axis=2))


def errors(rgba_uint8, ref: Reference) -> dict:
    """rmse, psnr, max_error, mean_error, edge_rmse, edge_pixels and ssim (module docstring)."""
    img = _rgb(rgba_uint8, ref)
    target = ref.image * 255.0
    d = img - target
    sq = d * d
    rmse = math.sqrt(float(sq.mean()))
    edge = np.asarray(ref.edge, dtype=bool)
    n_edge = int(edge.sum())
    return {
        "rmse": rmse,
        "psnr": 20.0 * math.log10(255.0 / rmse) if rmse > 0 else None,
        "max_error": float(np.abs(d).max()),
        "mean_error": float(np.abs(d).mean()),
        "edge_rmse": math.sqrt(float(sq[edge].mean())) if n_edge else None,
        "edge_pixels": n_edge,
        "ssim": _ssim(img, target),
    }


def error_map(rgba_uint8, ref: Reference) -> np.ndarray:
    """(h, w) float64: each pixel's mean absolute RGB difference from the reference, in levels."""
    return np.abs(_rgb(rgba_uint8, ref) - ref.image * 255.0).mean(axis=2)
