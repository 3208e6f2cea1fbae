"""`cosim paper`'s PX4 section: it reads a hil folder's hil.json metrics and judges the claim
from them (a folder written here with known numbers), or says the flights were not run."""

import json

import pytest

from cosim.paper import px4
from cosim.paper.report import build

KEYS = ("rms_true", "rms_current_rate", "current_hf_rms", "p99_rotor_acceleration")


def write_hil(folder, sensors, seed, values):
    """A bring-up folder with ``values[(mode, reference)] = number`` for every measure."""
    runs = [{"label": f"{m}_{r}", "mode": m, "reference": r, **{k: v for k in KEYS}}
            for (m, r), v in values.items()]  # fmt: skip
    folder.mkdir(parents=True)
    info = {"sensors": sensors, "seed": seed, "metrics": {"runs": runs, "speed": {}}}
    (folder / "hil.json").write_text(json.dumps(info))


def flights(root, smooth, snap, jerk, settings=("perfect", "default"), seeds=(1, 2, 3)):
    for seed in seeds:
        for s in settings:
            vals = {
                ("pvay", "smooth"): 9.0,
                ("rates", "smooth"): smooth(s, seed),
                ("rates", "min_snap"): snap(s, seed),
                ("rates", "min_jerk"): jerk(s, seed),
            }
            write_hil(root / f"seed{seed}" / s, s, seed, vals)


def test_verdict_rules():
    assert px4.verdict([1.0, 1.1], [[1.2, 1.3], [1.5, 2.0]]) == "holds"
    assert px4.verdict([1.0, 1.3], [[1.2, 1.4], [1.5, 2.0]]) == "unresolved"  # overlap
    assert px4.verdict([1.0, 1.3], [[0.9, 1.0], [1.5, 2.0]]) == "does not hold"
    assert px4.verdict([], [[1.0]]) == "not measured"


@pytest.mark.parametrize(
    ("snap_default", "claim"),
    [(2.0, "holds"), (1.0, "holds only with the perfect sensors")],
)
def test_the_section_reads_every_hil_json_and_judges_the_claim(tmp_path, snap_default, claim):
    root = tmp_path / "hil"
    flights(root, smooth=lambda s, seed: 1.0 + 0.01 * seed,
            snap=lambda s, seed: (2.0 if s == "perfect" else snap_default) + 0.01 * seed,
            jerk=lambda s, seed: 3.0)  # fmt: skip
    out = tmp_path / "paper"
    result = build(out, ["px4"], progress=False, hil=root)
    assert not result.failures
    text = (out / "report.md").read_text()
    assert f"The claim under PX4: **{claim}**" in text
    assert "24 runs" in text and "seeds 1, 2, 3" in text
    # the table gives the mean and the range over the seeds
    assert "1.02 (1.01–1.03)" in text
    rows = (out / "px4_hil_runs.csv").read_text().splitlines()
    assert len(rows) == 1 + 24


def test_the_steady_part_decides_where_every_run_has_it(tmp_path):
    """A rough switch into the smooth run (its whole-mission figures above the baselines')
    does not decide the comparison: the measures the steady part has are judged on it (the
    claim holds there), the current above 20 Hz over the whole mission (it does not), and
    the section says which."""
    root = tmp_path / "hil"
    flights(root, smooth=lambda s, seed: 5.0, snap=lambda s, seed: 2.0 + 0.01 * seed,
            jerk=lambda s, seed: 3.0, settings=("perfect",))  # fmt: skip
    for path in root.rglob("hil.json"):
        info = json.loads(path.read_text())
        for run in info["metrics"]["runs"]:
            quiet = 1.0 if run["reference"] == "smooth" else run["rms_current_rate"]
            run["steady"] = {"rms_current_rate": quiet, "p99_rotor_acceleration": quiet}
        path.write_text(json.dumps(info))
    out = tmp_path / "paper"
    assert not build(out, ["px4"], progress=False, hil=root).failures
    text = (out / "report.md").read_text()
    assert "perfect, RMS d(current)/dt: **holds**" in text
    assert "perfect, rotor acceleration, 99th percentile: **holds**" in text
    assert "perfect, current above 20 Hz, RMS: **does not hold**" in text
    assert "judged on each run's steady part" in text and "over the whole mission (" in text
    header = (out / "px4_hil_runs.csv").read_text().splitlines()[0]
    assert header.endswith("steady_rms_current_rate,steady_p99_rotor_acceleration")


def test_without_a_hil_folder_the_section_says_it_was_not_run(tmp_path):
    out = tmp_path / "paper"
    result = build(out, ["px4"], progress=False)
    assert not result.failures
    assert "Not run: no hil folder was given" in (out / "report.md").read_text()


def test_a_folder_without_metrics_is_said_so(tmp_path):
    (tmp_path / "empty").mkdir()
    build(tmp_path / "paper", ["px4"], progress=False, hil=tmp_path / "empty")
    assert "holds no hil metrics" in (tmp_path / "paper" / "report.md").read_text()


def test_cli_takes_the_hil_folder(tmp_path):
    import subprocess
    import sys

    root = tmp_path / "hil"
    flights(root, smooth=lambda s, seed: 1.0, snap=lambda s, seed: 0.5, jerk=lambda s, seed: 2.0,
            settings=("perfect",), seeds=(1,))  # fmt: skip
    out = tmp_path / "paper"
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "paper", "--only", "px4", "--hil",
                           str(root), "--out", str(out), "--no-progress"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "The claim under PX4: **does not hold**" in (out / "report.md").read_text()


def test_a_reference_always_flown_at_the_same_place_is_said_to_be_confounded(tmp_path):
    root = tmp_path / "hil"
    flights(root, smooth=lambda s, seed: 1.0, snap=lambda s, seed: 2.0, jerk=lambda s, seed: 3.0,
            settings=("perfect",))  # fmt: skip
    build(tmp_path / "paper", ["px4"], progress=False, hil=root)
    text = (tmp_path / "paper" / "report.md").read_text()
    assert "smooth: 1; min_snap: 2; min_jerk: 3" in text
    assert "not told apart from the order of the runs" in text
    # the same runs flown in another order as well: no longer confounded one to one
    write_hil(root / "reversed", "perfect", 4, {("rates", "min_jerk"): 3.0,
                                                ("rates", "min_snap"): 2.0,
                                                ("rates", "smooth"): 1.0})  # fmt: skip
    build(tmp_path / "paper2", ["px4"], progress=False, hil=root)
    text = (tmp_path / "paper2" / "report.md").read_text()
    assert "smooth: 1, 3; min_snap: 2; min_jerk: 1, 3" in text and "orders are mixed" in text
