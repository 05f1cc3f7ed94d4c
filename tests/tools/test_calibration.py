"""The shipped configs reproduce the published rates (archsim/tools/calibration.py), and frame time is linear
in the number of accumulation passes. Each check prints its deviation (pytest -s shows them)."""

from __future__ import annotations

import pytest

from archsim.tools import calibration


@pytest.mark.parametrize("check", calibration.CHECKS, ids=lambda c: c.name)
def test_calibration_figure(check):
    got = calibration.measure(check)
    deviation = got / check.target - 1
    print(f"\n{check.name} ({check.config}, {check.trace}): {got:,.0f} {check.unit}, published "
          f"{check.target:,.0f} ({check.source}): {100 * deviation:+.2f}%")
    assert abs(deviation) <= check.tolerance


@pytest.mark.parametrize("config", ["vgx.toml", "vgx-base.toml"])
def test_frame_time_is_linear_in_passes(config):
    fit = calibration.passes_study(config, passes=(1, 2, 3, 5, 8), triangles=500, size=128)
    print(f"\n{config}: per pass {1e3 * fit.per_pass:.4f} ms, fixed {1e3 * fit.fixed:.4f} ms, largest residual "
          f"{1e6 * fit.max_residual:.3f} us over {fit.passes}")
    assert fit.per_pass > 0 and fit.fixed > 0
    # linear: no point is further from the line than 1% of one pass's cost
    assert fit.max_residual <= 0.01 * fit.per_pass


def test_the_headline_counts_the_matched_rates_and_names_the_worst():
    """The report's opening table is computed from what it measured: one rate 7% off is counted out and named."""
    measured = [(c, c.target * (0.93 if i == 2 else 1.002)) for i, c in enumerate(calibration.CHECKS)]
    fits = [calibration.PassFit("vgx.toml", (1, 2), (0.02, 0.03), 0.01, 0.01, 1e-6),
            calibration.PassFit("vgx-base.toml", (1, 2), (0.2, 0.3), 0.1, 0.1, 0.0)]
    curves = {"vgx.toml": [(10, 751_000, "geometry_engine"), (20, 740_000, "geometry_engine"),
                           (50, 570_000, "area_engine")]}
    rows = dict(calibration.headline(measured, curves, fits))
    n = len(calibration.CHECKS)
    assert rows["published rates matched"].startswith(f"{n - 1} of {n} within")
    assert rows["worst match"].startswith(calibration.CHECKS[2].name) and "-7.00%" in rows["worst match"]
    assert "up to 20-pixel" in rows["lit triangle rate against size"]
    assert "limited by area_engine" in rows["lit triangle rate against size"]
    assert rows["a pass of the raster benchmark's scene"].endswith("10.0x")
