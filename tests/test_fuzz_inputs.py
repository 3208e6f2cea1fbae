"""A seeded fuzz of the input files (tests/fuzz_helpers.py): scenario TOML, SSD, sweep TOML,
plan files (the trajectory FMU's parser) and zenoh JSON5 configs, a few hundred mutations of
each. No traceback; every refusal is one line naming ``file:line``. The long run (tens of
thousands per kind) is benchmarks/fuzz_inputs.py."""

from __future__ import annotations

import fuzz_helpers as fh
import pytest

#: mutations per kind in the suite (about 2 to 4 s each here)
N = {"scenario": 300, "sweep": 300, "ssd": 300, "plan": 300, "shaped_plan": 200, "json5": 300}
SEED = 20261225


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "cache"))


@pytest.mark.parametrize("name", list(N))
def test_no_traceback_and_every_refusal_names_file_and_line(name, tmp_path):
    report = fh.fuzz(fh.targets()[name], tmp_path / name, N[name], SEED)
    found = [f"mutation {f.index}: {f.problem}\n--- text ---\n{f.text}" for f in report.findings]
    assert found == [], "\n\n".join(found[:3])
    assert report.runs == N[name]
    # the mutations reach past the syntax: some load, most are refused
    assert report.loaded > 0 and report.refused > report.runs // 2


def test_a_refusal_without_file_and_line_is_a_finding(tmp_path):
    """The check itself: a loader that refuses without a location, or raises something else,
    is reported (so the fuzz can fail)."""
    from cosim.spec import ScenarioError

    path = tmp_path / "x.toml"
    path.write_text("")

    def vague(p):
        raise ScenarioError(str(p), None, "no line")

    def crash(p):
        raise KeyError("boom")

    def ok(p):
        return None

    base = fh.targets()["scenario"]
    for load, verdict in ((vague, "refusal without file:line"), (crash, "traceback"),
                          (ok, None)):  # fmt: skip
        target = fh.Target("t", ".toml", base.seed, load, base.refusals, base.ops)
        problem = fh.check_one(target, path)
        assert (problem is None) if verdict is None else problem.startswith(verdict), problem


def test_a_trajectory_fmu_names_a_plan_file_and_its_line(tmp_path):
    """The FMU reads the file the fuzz parses: its refusal is ``<file>:<line>: ...``."""
    from cosim.fmi import FmuInitError, FmuInstance
    from cosim.fmi.catalogue import DEFAULT_FMU_DIR, build_fmus

    fmu = build_fmus(DEFAULT_FMU_DIR, ["trajectory"])["trajectory"]
    plan = tmp_path / "bad.plan"
    plan.write_text("cosim-plan 1\n# a comment\naxes x\nhold duration 1 at 0 0\n")
    with pytest.raises(FmuInitError) as info:
        FmuInstance(fmu, "t", {"plan": str(plan)})
    assert f"{plan}:4: unexpected '0'" in str(info.value)
