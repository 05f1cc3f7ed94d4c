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
