import os

import pytest

from hypothesis import HealthCheck, settings

# CI runs the same examples every time (a failure there reproduces locally with HYPOTHESIS_PROFILE=ci);
# locally each run explores new ones.
settings.register_profile("default", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("ci" if os.environ.get("CI") or os.environ.get("HYPOTHESIS_PROFILE") == "ci" else "default")


# CI installs Mesa (libosmesa6) and sets ARCHSIM_REQUIRE_MESA=1: there a Mesa oracle test that skips is
# a failure, so the oracle always runs where it can.
@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if os.environ.get("ARCHSIM_REQUIRE_MESA") == "1" and report.skipped and "Mesa oracle" in str(report.longrepr):
        report.outcome = "failed"


# The suite's first compile, on an empty numba cache: every listed kernel build, side by side on every
# core, before the workers start. Each worker would otherwise compile what its tests need, and two
# workers needing one build take turns (jit's build locks), one core idle. A warm cache costs only
# reading the builds' cache indexes here.
def pytest_sessionstart(session):
    if hasattr(session.config, "workerinput") or os.environ.get("ARCHSIM_JIT", "1") == "0":
        return
    import time

    from archsim.core import kernel_builds

    builds = kernel_builds.uncached(kernel_builds.listed())
    if builds:
        t0 = time.perf_counter()
        kernel_builds.compile_builds(builds)
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            reporter.write_line(f"archsim: {len(builds)} kernel builds compiled side by side before the tests "
                                f"({time.perf_counter() - t0:.0f} s)")
