"""The generated references are up to date, and the README's quickstart is what CI runs."""

import re
from pathlib import Path

import pytest

from archsim.tools.docs import documents

ROOT = Path(__file__).resolve().parents[2]


def test_generated_references_match_the_code():
    for rel, text in documents().items():
        assert (ROOT / rel).read_text(encoding="utf-8") == text, f"{rel} is stale: run `archsim docs`"


def quickstart_lines() -> list[str]:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Quickstart", 1)[1]
    blocks = re.findall(r"```(?:\w+)?\n(.*?)```", section, re.S)
    return [line for line in blocks[0].splitlines() if line.strip()]


def test_readme_quickstart_has_two_lines_and_ci_runs_the_second_unchanged():
    lines = quickstart_lines()
    assert len(lines) == 2
    assert "archsim run configs/" in lines[0] and "pytest" in lines[1]
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert lines[1] in ci


@pytest.mark.parametrize("name", ["accum-demo", "lit-mesh"])
def test_shipped_traces_are_what_their_scripts_make(tmp_path, name):
    import importlib.util
    import numpy as np

    script = ROOT / "traces" / f"make_{name.replace('-', '_')}.py"
    spec = importlib.util.spec_from_file_location(script.stem, script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(tmp_path / f"{name}.jsonl")
    assert (tmp_path / f"{name}.jsonl").read_text() == (ROOT / "traces" / f"{name}.jsonl").read_text()
    new, old = np.load(tmp_path / f"{name}.npz"), np.load(ROOT / "traces" / f"{name}.npz")
    assert new.files == old.files and all(np.array_equal(new[k], old[k]) for k in new.files)
