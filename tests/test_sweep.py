"""`cosim sweep`: sweep files and their errors, designs, the case rows against `cosim run`'s own
summary, the local cluster against the in-process runs, failures recorded, a kill -9 resumed,
Ctrl-C, the report, and who may reach the cluster (TLS, the refused tcp:// scheduler, another
local user, the dashboard)."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import wait_for

from cosim.spec import ScenarioError
from cosim.sweep import design
from cosim.sweep.spec import parse_sweep, spec_from_flags
from cosim.sweep.store import RUN_COLUMNS, read_cases

STOP = 0.5  # s of the cube mission per case: short cases, the same code
N_KILL = 300  # cases of the sweeps that are killed (several seconds of work)


def sweep_file(tmp_path: Path, body: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(body).lstrip(), encoding="utf-8")
    return p


def table_dict(folder: Path, drop=RUN_COLUMNS) -> dict:
    t = read_cases(folder)
    return {n: t.column(n).to_pylist() for n in t.column_names if n not in drop}


# --------------------------------------------------------------------------- bad input
BAD = [
    ('"motorx_*.R_e" = { low = 0.1, high = 0.2, count = 2 }', 8, "matches no component"),
    ('"motor_1.R_x" = { low = 0.1, high = 0.2, count = 2 }', 8, "unknown parameter motor_1.R_x"),
    ('"motor_1.R_e" = { values = [] }', 8, "empty grid"),
    ('"motor_1.R_e" = { low = 0.2, high = 0.1, count = 2 }', 8, "must be <= high"),
    ('"motor_1.R_e" = { low = -1.0, high = 0.1, count = 2 }', 8, "the model rejects it"),
    ('"motor_1.mode" = { low = 0.5, high = 1.0, count = 2 }', 8, "is Integer"),
    ('"motor_1.R_e" = { low = 0.1, high = 0.2 }', 8, "a grid needs count"),
]


@pytest.mark.parametrize("line, lineno, message", BAD)
def test_bad_input_is_one_line_with_file_and_line(tmp_path, line, lineno, message):
    from cosim.sweep.runner import prepare

    path = sweep_file(tmp_path, f"""
        # a sweep with one mistake
        scenario = "quad_cube"
        stop_time = {STOP}

        [sweep]
        method = "grid"
        [sweep.parameters]
        {line}
        """)
    with pytest.raises(ValueError) as info:
        spec = parse_sweep(path.read_text(), path)
        prepare(spec, values=design.cases(spec))
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(f"{path}:{lineno}: "), text
    assert message in text


def test_unknown_key_and_bad_method_name_their_line(tmp_path):
    path = sweep_file(tmp_path, """
        scenario = "quad_cube"
        [sweep]
        method = "halton"
        """)
    with pytest.raises(ScenarioError, match=rf"^{path}:3: sweep.method must be one of"):
        parse_sweep(path.read_text(), path)
    path = sweep_file(tmp_path, """
        scenario = "quad_cube"
        [sweep]
        methd = "grid"
        """)
    with pytest.raises(ScenarioError, match=rf"^{path}:3: unknown key 'methd'"):
        parse_sweep(path.read_text(), path)


def test_flags_errors_name_the_flag():
    with pytest.raises(ValueError, match="--vary motor_1.R_e: expected LOW:HIGH:COUNT"):
        spec_from_flags("quad_cube", ["motor_1.R_e=0.1:0.2"])
    with pytest.raises(ValueError, match="matches no component"):
        spec_from_flags("quad_cube", ["rotor_*.R_e=0.1:0.2:3"])
    from cosim.sweep.runner import prepare

    spec = spec_from_flags("quad_cube", ["motor_*.R_x=0.1:0.2:3"])
    with pytest.raises(ValueError, match=r"^--vary motor_\*\.R_x: unknown parameter motor_1\.R_x"):
        prepare(spec)
    spec = spec_from_flags("quad_cube", ["motor_*.R_e=0.1:0.2:3"], metrics=["swing"])
    with pytest.raises(ValueError, match=r"^--metrics: metric 'swing': not a summary metric"):
        prepare(spec)


def test_cli_bad_input_exit_code_2_before_anything_is_written(tmp_path):
    path = sweep_file(tmp_path, """
        scenario = "quad_cube"
        [sweep.parameters]
        "motor_*.R_e" = { low = 0.1, high = 0.2, count = 0 }
        """)
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", str(path), "--out",
                           str(out), "--no-progress"], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and f"{path}:3:" in proc.stderr
    assert not out.exists()


# --------------------------------------------------------------------------- designs
def test_grid_globs_link_parameters_and_the_product_is_full(tmp_path):
    spec = spec_from_flags("quad_cube", ["motor_*.R_e=0.08:0.12:3", "body.mass=1.9,2.1"],
                           stop_time=STOP)  # fmt: skip
    assert spec.parameters[0].targets == tuple((f"motor_{i}", "R_e") for i in range(1, 5))
    cases = design.cases(spec)
    assert len(cases) == 6
    assert sorted(cases) == sorted((r, m) for r in (0.08, 0.1, 0.12) for m in (1.9, 2.1))


@pytest.mark.parametrize("method", ["random", "lhs", "sobol"])
def test_random_designs_stay_in_range_and_repeat_with_their_seed(tmp_path, method):
    path = sweep_file(tmp_path, f"""
        scenario = "quad_cube"
        [sweep]
        method = "{method}"
        samples = 16
        seed = 3
        [sweep.parameters]
        "motor_*.R_e" = {{ low = 0.05, high = 0.2, log = true }}
        "body.mass" = {{ low = 1.5, high = 2.5 }}
        "controller.feedforward" = {{ range = [0, 1] }}
        """)
    spec = parse_sweep(path.read_text(), path)
    a, b = design.cases(spec), design.cases(parse_sweep(path.read_text(), path))
    assert a == b
    assert len(a) == (16 * 5 if method == "sobol" else 16)
    r = np.array([c[0] for c in a])
    m = np.array([c[1] for c in a])
    assert r.min() >= 0.05 and r.max() <= 0.2 and m.min() >= 1.5 and m.max() <= 2.5
    assert {c[2] for c in a} <= {0, 1} and all(isinstance(c[2], int) for c in a)
    if method == "lhs":  # one point in each of the 16 strata of every axis
        strata = np.floor((m - 1.5) / 1.0 * 16).astype(int)
        assert sorted(strata) == list(range(16))


# --------------------------------------------------------------------------- running
def run_in_process(tmp_path, vary, name="a", **kw):
    from cosim.sweep.driver import run_sweep

    spec = spec_from_flags("quad_cube", vary, stop_time=STOP, **kw)
    return run_sweep(spec, out=tmp_path / name, workers=1, progress=False, plots=False)


def test_case_metrics_are_cosim_runs_summary(tmp_path):
    """A case's row holds what `cosim run`'s summary computes for the same run."""
    from cosim.results import metrics
    from cosim.run import run_local
    from cosim.spec import load_scenario

    res = run_in_process(tmp_path, ["motor_*.R_e=0.09,0.11"])
    assert res.status == "ok" and res.ok == 2
    rows = table_dict(res.folder)
    sc = load_scenario("quad_cube").with_overrides(stop_time=STOP)
    sc = sc.with_parameters({f"motor_{i}": {"R_e": 0.11} for i in range(1, 5)})
    record = run_local(sc, backend="native")
    expected = metrics(record)
    k = rows["motor_*.R_e"].index(0.11)
    for name in ("tracking_error_rms_m", "max_tilt_deg", "electrical_energy_J", "max_current_A"):
        assert rows[name][k] == expected[name]
    assert rows[name][0] != rows[name][1]


def test_local_cluster_gives_the_in_process_table(tmp_path):
    from cosim.sweep.driver import run_sweep

    vary = ["motor_*.R_e=0.08:0.12:3", "body.mass=1.9,2.1"]
    one = run_in_process(tmp_path, vary, "one")
    spec = spec_from_flags("quad_cube", vary, stop_time=STOP)
    two = run_sweep(spec, out=tmp_path / "two", workers=2, progress=False, plots=False)
    assert one.status == two.status == "ok"
    assert table_dict(one.folder) == table_dict(two.folder)
    workers = set(read_cases(two.folder).column("worker").to_pylist())
    assert all(w.startswith("tls://127.0.0.1:") for w in workers)
    import json

    meta = json.loads((two.folder / "sweep.json").read_text())
    assert meta["cluster"]["kind"] == "local" and meta["cluster"]["workers"] == 2
    assert meta["cluster"]["address"].startswith("tls://127.0.0.1:")
    assert meta["cluster"]["security"].startswith("tls (temporary")
    assert meta["cluster"]["dashboard"] == ""
    assert meta["versions"]["dask"] and meta["versions"]["pyarrow"]
    assert meta["counts"] == {"done": 6, "ok": 6, "failed": 0}


def test_a_failing_case_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    from cosim.sweep.runner import ScenarioRunner

    real = ScenarioRunner._run  # what a case runs (its record and backend)

    def sometimes(self, values, *args):
        if values[0] == 0.1:
            raise RuntimeError("component 'motor_1': a deliberate failure\nsecond line")
        return real(self, values, *args)

    monkeypatch.setattr(ScenarioRunner, "_run", sometimes)
    res = run_in_process(tmp_path, ["motor_*.R_e=0.08:0.12:3"])
    assert res.status == "failed" and (res.ok, res.failed) == (2, 1)
    rows = table_dict(res.folder)
    assert rows["status"] == ["ok", "failed", "ok"]
    assert rows["error"][1] == "component 'motor_1': a deliberate failure | second line"
    assert math.isnan(rows["tracking_error_rms_m"][1])
    summary = (res.folder / "summary.md").read_text()
    assert "## Failures" in summary and "a deliberate failure" in summary


def test_signals_are_kept_decimated(tmp_path):
    res = run_in_process(tmp_path, ["motor_*.R_e=0.09,0.11"], signals=["body.z", "motor_1.current"],
                         every=0.01)  # fmt: skip
    import pyarrow.parquet as pq

    files = sorted((res.folder / "signals").iterdir())
    assert [f.name for f in files] == ["case-000000.parquet", "case-000001.parquet"]
    t = pq.read_table(files[0])
    assert t.column_names == ["time", "body.z", "motor_1.current"]
    time = t.column("time").to_numpy()
    assert len(time) == round(STOP / 0.01) + 1
    assert np.allclose(np.diff(time), 0.01)


# --------------------------------------------------------------------------- kill, resume, Ctrl-C
def _sweep_cmd(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", "sweep", "quad_cube", "--vary",
            f"motor_*.R_e=0.08:0.12:{N_KILL}", "--stop-time", str(STOP), "--workers", "1",
            "--out", str(out), "--no-progress", "--no-plots", *extra]  # fmt: skip


def _parts(folder: Path) -> int:
    d = folder / "cases.parquet"
    return len([p for p in d.iterdir() if p.suffix == ".parquet"]) if d.is_dir() else 0


def test_kill_9_then_resume_gives_the_uninterrupted_table(tmp_path):
    full = tmp_path / "full"
    subprocess.run(_sweep_cmd(full), check=True, capture_output=True, timeout=600)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(_sweep_cmd(killed), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        wait_for(lambda: _parts(killed) >= 1 or proc.poll() is not None, timeout=300,
                 what="a first part of cases.parquet")  # fmt: skip
        proc.kill()
    finally:
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, "the sweep ended before it could be killed"
    partial = read_cases(killed)
    assert 0 < partial.num_rows < N_KILL
    import json

    assert json.loads((killed / "sweep.json").read_text())["status"] == "running"
    resumed = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", "--resume",
                              str(killed), "--workers", "1", "--no-progress", "--no-plots"],
                             capture_output=True, text=True, timeout=600)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert f"({N_KILL - partial.num_rows} run now)" in resumed.stdout
    assert table_dict(killed) == table_dict(full)
    assert json.loads((killed / "sweep.json").read_text())["status"] == "ok"


def test_ctrl_c_cancels_closes_the_cluster_and_exits_130(tmp_path):
    out = tmp_path / "int"
    cmd = _sweep_cmd(out)
    cmd[cmd.index("--workers") + 1] = "2"
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: _parts(out) >= 1 or proc.poll() is not None, timeout=300,
                 what="a first part of cases.parquet")  # fmt: skip
        children = _children(proc.pid)
        assert children, "no worker processes seen"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    import json

    meta = json.loads((out / "sweep.json").read_text())
    assert meta["status"] == "interrupted"
    assert read_cases(out).num_rows == meta["counts"]["done"] > 0
    wait_for(lambda: not any(_alive(pid) for pid in children), timeout=60,
             what="the worker processes to end")  # fmt: skip


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


# --------------------------------------------------------------------------- report
def test_report_redraws_summary_and_plots(tmp_path):
    from cosim.sweep.report import write_report

    path = sweep_file(tmp_path, f"""
        scenario = "quad_cube"
        stop_time = {STOP}
        [sweep]
        method = "sobol"
        samples = 8
        seed = 1
        [sweep.parameters]
        "motor_*.R_e" = {{ low = 0.08, high = 0.12 }}
        "body.mass" = {{ low = 1.8, high = 2.2 }}
        [sweep.outputs]
        metrics = ["tracking_error_rms_m", "electrical_energy_J"]
        """)
    from cosim.sweep.driver import run_sweep

    res = run_sweep(parse_sweep(path.read_text(), path), out=tmp_path / "r", workers=1,
                    progress=False)  # fmt: skip
    assert res.cases == 32 and res.status == "ok"
    for f in res.folder.iterdir():
        if f.suffix in (".png", ".md"):
            f.unlink()
    files = {f.name for f in write_report(res.folder)}
    assert {"summary.md", "histograms.png", "sensitivity.png",
            "metric_electrical_energy_J.png"} <= files  # fmt: skip
    text = (res.folder / "summary.md").read_text()
    assert "S1 / ST body.mass" in text
    # energy grows with the mass: its SRC on the mass is positive and the largest
    from cosim.sweep.report import load, sensitivity

    meta, cols = load(res.folder)
    s = sensitivity(meta, cols)["electrical_energy_J"]
    assert s["src"][1] > abs(s["src"][0]) and s["src"][1] > 0
    assert s["sobol"][1][1] > s["sobol"][1][0]
    assert os.path.getsize(res.folder / "sensitivity.png") > 0


# --------------------------------------------------------------------------- shipped sweeps
def test_shipped_sweeps_pass_every_check():
    from cosim.sweep.runner import prepare
    from cosim.sweep.spec import load_sweep, shipped_sweeps

    shipped = shipped_sweeps()
    assert {"motor_resistance", "sensor_seeds"} <= set(shipped)
    for path in shipped.values():
        spec = load_sweep(path)
        runner = prepare(spec, values=design.cases(spec))
        assert runner.metrics == spec.metrics


def test_the_gyro_seed_changes_the_flight_and_repeats_with_itself(tmp_path):
    """sensor_seeds' scenario: the controller's roll rate comes from the gyro, so its seed
    changes the tracking; the same seed gives the same row."""
    from cosim.sweep.driver import run_sweep

    spec = spec_from_flags("quad_cube_gyro", ["sensors.seed=1,2,1"], stop_time=STOP,
                           settings=["sensors.gyro_turn_on_bias=0.01"])  # fmt: skip
    res = run_sweep(spec, out=tmp_path / "g", workers=1, progress=False, plots=False)
    assert res.status == "ok"
    rms = table_dict(res.folder)["tracking_error_rms_m"]
    assert rms[0] == rms[2] != rms[1]


# --------------------------------------------------------------------------- workers that die
class DyingRunner:
    """Squares its case; kills its worker process at case 3 — once (a marker file remembers),
    or every time (``always``)."""

    def __init__(self, marker: Path, always: bool = False):
        self.marker, self.always = marker, always

    def __call__(self, case: int) -> int:
        if case == 3 and (self.always or not self.marker.exists()):
            self.marker.touch()
            os._exit(1)
        return case * case

    def failed(self, case: int, message: str) -> str:
        return f"failed: {message}"


@pytest.mark.parametrize("always", [False, True])
def test_a_dead_worker_is_retried_and_a_case_that_kills_every_worker_fails_alone(tmp_path,
                                                                                 always):
    import cloudpickle

    from cosim.sweep.engine import execute

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import it
    try:
        results = execute(DyingRunner(tmp_path / "died", always), list(range(6)), workers=2,
                          batch=1)  # fmt: skip
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert (tmp_path / "died").exists()
    expected = [0, 1, 4, 9, 16, 25]
    if always:
        assert results[:3] + results[4:] == expected[:3] + expected[4:]
        assert results[3].startswith("failed: task failed: KilledWorker")
        assert "\n" not in results[3]
    else:
        assert results == expected


# --------------------------------------------------------------------------- security
def _dask_tls_files(folder: Path) -> tuple[Path, Path, Path]:
    """A CA, a certificate and its key (0600) for a test cluster: Dask's temporary credentials
    written out (one self-signed certificate for every role)."""
    from distributed import Security

    sec = Security.temporary()
    folder.mkdir(parents=True, exist_ok=True)
    ca, cert, key = folder / "ca.pem", folder / "cert.pem", folder / "key.pem"
    ca.write_text(sec.tls_ca_file)
    cert.write_text(sec.tls_scheduler_cert)
    key.touch(mode=0o600)
    key.write_text(sec.tls_scheduler_key)
    return ca, cert, key


@pytest.fixture
def no_dask_tls_config():
    """Dask's configuration without client credentials, whatever the machine's says."""
    import dask
    import distributed  # noqa: F401 - its defaults loaded first: set() restores them on exit

    with dask.config.set({"distributed.comm.tls.ca-file": None,
                          "distributed.comm.tls.client.cert": None,
                          "distributed.comm.tls.client.key": None}):  # fmt: skip
        yield


@pytest.mark.parametrize("kwargs, message", [
    ({"scheduler": "tcp://10.0.0.1:8786"}, "a tcp:// Dask scheduler is unauthenticated"),
    ({"scheduler": "10.0.0.1:8786"}, "a tcp:// Dask scheduler is unauthenticated"),
    ({"scheduler": "ws://10.0.0.1:8786"}, "or --insecure"),
    ({"scheduler": "tls://10.0.0.1:8786"}, "needs the client's CA, certificate and key"),
    ({"scheduler": "tls://10.0.0.1:8786", "insecure": True}, "--insecure is for an unauth"),
    ({"scheduler": "tcp://10.0.0.1:8786", "insecure": True, "dashboard": True}, "--dashboard"),
    ({"workers": 2, "insecure": True}, "the local cluster always uses TLS"),
    ({"workers": 1, "dashboard": True}, "--dashboard needs a cluster"),
])  # fmt: skip
def test_unauthenticated_schedulers_and_misplaced_flags_are_refused(kwargs, message,
                                                                    no_dask_tls_config):
    from cosim.sweep.engine import Executor

    with pytest.raises(ValueError, match=message) as info:
        Executor(**kwargs)
    assert "\n" not in str(info.value)


def test_dask_security_files_are_checked_in_one_line(tmp_path, no_dask_tls_config):
    from cosim.sweep.engine import Executor
    from cosim.sweep.security import load

    ca, cert, key = _dask_tls_files(tmp_path / "tls")
    with pytest.raises(ValueError, match="is for a tls:// scheduler"):
        Executor(scheduler="tcp://10.0.0.1:8786", security=load(f"{ca},{cert},{key}"),
                 insecure=True)  # fmt: skip
    with pytest.raises(ValueError, match="makes its own temporary credentials"):
        Executor(workers=2, security=load(f"{ca},{cert},{key}"))
    with pytest.raises(ValueError, match=r"CA,CERT\[,KEY\] \(2 or 3"):
        load(str(ca))
    with pytest.raises(ValueError, match=r"\(KEY\): no such file"):
        load(f"{ca},{cert},{tmp_path / 'nothing.pem'}")
    with pytest.raises(ValueError, match=r"\(CA\): .* is not a PEM file"):
        load(f"{_text(tmp_path)},{cert}")
    key.chmod(0o644)
    with pytest.raises(ValueError, match=r"open to group or others \(mode 0644\); chmod 600"):
        load(f"{ca},{cert},{key}")
    key.chmod(0o600)
    with pytest.raises(ValueError, match="cannot load the client's TLS credentials"):
        other = _dask_tls_files(tmp_path / "other")[1]
        load(f"{ca},{other},{key}")  # a certificate that is not the key's
    config = tmp_path / "tls" / "dask.yaml"
    config.write_text("distributed:\n  comm:\n    tls:\n      ca-file: ca.pem\n")
    with pytest.raises(ValueError, match=rf"{config}: distributed.comm.tls.client.cert must"):
        load(str(config))
    config.write_text("distributed: [\n")
    with pytest.raises(ValueError, match=rf"{config}:2: not a Dask configuration file"):
        load(str(config))


def _text(tmp_path: Path) -> Path:
    p = tmp_path / "not.pem"
    p.write_text("hello\n")
    return p


@contextlib.contextmanager
def _in_process_scheduler(scratch: Path, security=None):
    """A scheduler and one worker thread in this process (``security``: TLS, else tcp), Dask's
    scratch space in ``scratch`` (the worker's, and the one Dask makes in its temporary
    directory whatever the worker is given)."""
    import logging

    import dask
    from distributed import LocalCluster

    with dask.config.set({"temporary-directory": str(scratch)}), LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, scheduler_port=0,
            host="127.0.0.1", protocol="tls://" if security else "tcp://", security=security,
            dashboard_address="127.0.0.1:0", local_directory=scratch,
            silence_logs=logging.CRITICAL) as cluster:  # fmt: skip
        yield cluster


class Square:
    """A runner of a few microseconds (the cluster's path, not a scenario's)."""

    def __call__(self, case: int) -> int:
        return case * case


def test_a_tls_scheduler_with_dask_security_and_a_tcp_one_with_insecure(tmp_path,
                                                                       no_dask_tls_config):
    import json

    from distributed import Security

    from cosim.sweep.driver import run_sweep
    from cosim.sweep.engine import execute
    from cosim.sweep.security import load

    ca, cert, key = _dask_tls_files(tmp_path / "tls")
    (tmp_path / "tls" / "dask.yaml").write_text(
        "distributed:\n  comm:\n    tls:\n      ca-file: ca.pem\n"
        "      client:\n        cert: cert.pem\n        key: key.pem\n")  # fmt: skip
    spec = spec_from_flags("quad_cube", ["body.mass=1.9,2.1"], stop_time=STOP)
    server = Security(require_encryption=True, tls_ca_file=str(ca), tls_scheduler_cert=str(cert),
                      tls_scheduler_key=str(key), tls_worker_cert=str(cert),
                      tls_worker_key=str(key), tls_client_cert=str(cert),
                      tls_client_key=str(key))  # fmt: skip
    with _in_process_scheduler(tmp_path / "scratch", server) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://")
        creds = load(str(tmp_path / "tls" / "dask.yaml"))
        res = run_sweep(spec, out=tmp_path / "tls-sweep", scheduler=address, progress=False,
                        plots=False, security=creds)  # fmt: skip
        assert res.status == "ok" and res.ok == 2
        meta = json.loads((res.folder / "sweep.json").read_text())
        assert meta["cluster"]["security"] == f"tls (--dask-security {tmp_path}/tls/dask.yaml)"
        assert set(read_cases(res.folder).column("worker").to_pylist()) == set(
            cluster.scheduler_info["workers"])  # fmt: skip
    with _in_process_scheduler(tmp_path / "scratch") as cluster:
        address = cluster.scheduler_address
        with pytest.raises(ValueError, match="--insecure"):
            run_sweep(spec, out=tmp_path / "refused", scheduler=address, progress=False)
        assert not (tmp_path / "refused").exists()
        with pytest.raises(ValueError, match="--insecure"):
            execute(Square(), [1, 2], scheduler=address)
        assert execute(Square(), [1, 2, 3], scheduler=address, insecure=True) == [1, 4, 9]


def test_cli_refuses_a_tcp_scheduler_in_one_line_before_anything_is_written(tmp_path):
    env = {**os.environ, "COSIM_DASK_SCHEDULER": "tcp://127.0.0.1:9"}
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", "quad_cube", "--vary",
                           "body.mass=1.9,2.1", "--out", str(tmp_path / "s"), "--no-progress"],
                          capture_output=True, text=True, timeout=120, env=env)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "cosim sweep: error: --scheduler tcp://127.0.0.1:9: a tcp:// Dask scheduler is "
        "unauthenticated (whoever reaches it runs code as the workers' user and forges "
        "results): use tls:// with --dask-security, or --insecure"]  # fmt: skip
    assert not (tmp_path / "s").exists()


#: run by root, which drops to uid 65534 once the modules are loaded (the interpreter's own
#: files may be unreadable to that uid), then tries each way (``ways``: plain TCP, TLS with a
#: certificate of its own that does not check the server's) into each target (argv[1:], JSON:
#: the scheduler's address and every Dask port): each port, and ``Client(...).run`` on the
#: scheduler. One JSON line: what happened, per target (in the order: ports, then clients).
ATTACK = r"""
import asyncio, json, os, ssl, sys
import distributed.comm.tcp
from distributed import Client, Security
from distributed.comm import connect

own = Security.temporary()
ctx = own.get_connection_args("client")["ssl_context"]
ctx.check_hostname = False
ctx.verify_mode = ssl.CERT_NONE

async def probe(address, tls):
    comm = await connect(("tls://" if tls else "tcp://") + address.split("://")[-1], timeout=5,
                         ssl_context=ctx if tls else None)
    await comm.write({"op": "identity"})
    return "identity: " + str((await comm.read()).get("type"))

async def client(address, security):
    async with Client(address, security=security, asynchronous=True, timeout=5) as c:
        on_scheduler = await c.run_on_scheduler(os.getuid)
        return f"ran: scheduler {on_scheduler} workers {await c.run(os.getuid)}"

async def bounded(job):
    try:
        return "OPEN " + await asyncio.wait_for(job, 15)
    except BaseException as exc:
        return "refused " + type(exc).__name__

async def attack(target):
    scheduler, addresses, ways = target["scheduler"], target["addresses"], target["ways"]
    jobs = [probe(a, tls) for a in addresses for tls in ways]
    jobs += [client(("tls://" if tls else "tcp://") + scheduler.split("://")[-1],
                    own if tls else None) for tls in ways]
    return await asyncio.gather(*(bounded(j) for j in jobs))

async def main(targets):
    return await asyncio.gather(*(attack(t) for t in targets))

asyncio.run(asyncio.sleep(0))
os.setgroups([]); os.setgid(65534); os.setuid(65534)
targets = [json.loads(a) for a in sys.argv[1:]]
print(json.dumps({"uid": os.getuid(), "results": asyncio.run(main(targets))}))
"""


def _as_nobody(*targets: tuple[str, list[str], list[bool]]) -> list[list[str]]:
    """:data:`ATTACK` as uid 65534 against each (scheduler, Dask addresses, ways: TLS?)."""
    import json

    argv = [json.dumps({"scheduler": s, "addresses": a, "ways": w}) for s, a, w in targets]
    proc = subprocess.run([sys.executable, "-c", ATTACK, *argv], cwd="/", capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["uid"] == 65534
    return out["results"]


def _listening(pid: int) -> list[tuple[str, int]]:
    """The TCP addresses ``pid`` and its descendants listen on."""
    import psutil

    me = psutil.Process(pid)
    found = []
    for p in [me, *me.children(recursive=True)]:
        conns = getattr(p, "net_connections", None) or p.connections
        found += [(c.laddr.ip, c.laddr.port) for c in conns("inet") if c.status == "LISTEN"]
    return found


def _http_status(url: str) -> int:
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=10) as reply:
            return reply.status
    except urllib.error.HTTPError as exc:
        return exc.code


def _require_root() -> None:
    if os.geteuid() != 0:
        from conftest import unavailable

        unavailable("needs root: the test drops to uid 65534 to play another local user")


def test_another_local_user_cannot_run_code_on_the_local_cluster(tmp_path):
    """The review's attack (``Client(addr).run(os.getuid)`` as uid 65534) against the sweep's
    local cluster fails on every port; against an unauthenticated scheduler, the same script
    gets in (the control: the attack works where there is a hole)."""
    _require_root()
    from cosim.sweep.engine import Executor

    with _in_process_scheduler(tmp_path) as open_cluster:
        theirs = set(_listening(os.getpid()))  # the control's ports
        with Executor(2) as ex:
            results = _attack_the_local_cluster(ex, open_cluster.scheduler_address, theirs)
    control, results, listening, pages = results
    assert control[0] == "OPEN identity: Scheduler", control
    assert control[1].startswith("OPEN ran: scheduler 0 workers {"), control
    assert all(r.startswith("refused ") for r in results), results
    assert listening and {ip for ip, _ in listening} == {"127.0.0.1"}, listening
    assert set(pages.values()) == {404}, pages  # no dashboard, no metrics, on every server


def _attack_the_local_cluster(ex, hole: str, theirs: set):
    """The attacks on ``hole`` (the control) and on ``ex``'s cluster; the addresses the
    cluster listens on; the status of Dask's pages on each of its HTTP servers."""
    info = ex.client.scheduler_info(n_workers=-1)["workers"]
    addresses = [ex.info.address, *info, *(w["nanny"] for w in info.values())]
    assert len(addresses) == 5 and all(a.startswith("tls://127.0.0.1:") for a in addresses)
    control, results = _as_nobody((hole, [hole], [False]),
                                  (ex.info.address, addresses, [False, True]))  # fmt: skip
    assert len(results) == 2 * len(addresses) + 2
    assert ex.client.run(os.getuid) == dict.fromkeys(info, os.getuid())  # still serving
    listening = set(_listening(os.getpid())) - theirs
    # the HTTP servers (the scheduler's and the workers'): every port that is not Dask's
    http = {port for _, port in listening} - {int(a.rsplit(":", 1)[1]) for a in addresses}
    assert ex.cluster.scheduler.http_server.port in http and len(http) == 3, listening
    pages = {(port, path): _http_status(f"http://127.0.0.1:{port}{path}") for port in http
             for path in ("/", "/status", "/info/main/workers.html", "/metrics",
                          "/health")}  # fmt: skip
    return control, results, listening, pages


def test_the_dashboard_listens_on_127_0_0_1_only():
    import socket

    import psutil

    from cosim.sweep.engine import Executor

    with Executor(2, dashboard=True) as ex:
        url = ex.info.dashboard
        assert url.startswith("http://127.0.0.1:")
        port = int(url.rsplit(":", 1)[1].strip("/"))
        status = _http_status(f"http://127.0.0.1:{port}/info/main/workers.html")
        listening = _listening(os.getpid())
        others = [a.address for addrs in psutil.net_if_addrs().values() for a in addrs
                  if a.family == socket.AF_INET and not a.address.startswith("127.")]  # fmt: skip
        refused = []
        for host in others:
            with socket.socket() as s:
                s.settimeout(10)
                refused.append(s.connect_ex((host, port)) != 0)
    assert status == 200
    assert ("127.0.0.1", port) in listening, listening
    assert {ip for ip, _ in listening} == {"127.0.0.1"}, listening
    assert all(refused), others


def test_a_local_cluster_without_workers_fails_in_one_line_not_forever(monkeypatch):
    """A worker whose restart failed leaves the local cluster empty (Dask logs it and waits):
    the sweep's wait ends after ``NO_WORKER_TIMEOUT`` s, naming why."""
    from cosim.sweep import engine

    monkeypatch.setattr(engine, "NO_WORKER_TIMEOUT", 1.0)
    with engine.Executor(2) as ex:
        ex.cluster.scale(0)
        wait_for(lambda: not ex.cluster.scheduler.workers, timeout=60,
                 what="the workers to leave")  # fmt: skip
        got = []
        with pytest.raises(engine.ClusterLost, match="no worker for 1 s") as info:
            ex.map(Square(), [1, 2], got.extend)
    assert got == [] and "\n" not in str(info.value)


def test_a_local_cluster_that_fails_to_start_leaves_no_scratch_folder(monkeypatch, tmp_path):
    """Its scratch space (the workers' local directories) and Dask settings go with it."""
    import dask
    import distributed

    from cosim.sweep import engine

    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))

    def no_cluster(*args, **kwargs):
        raise RuntimeError("the cluster could not start")

    monkeypatch.setattr(distributed, "LocalCluster", no_cluster)
    preload = dask.config.get("distributed.worker.preload")
    ex = engine.Executor(2)
    with pytest.raises(RuntimeError, match="could not start"):
        ex.open()
    assert list(tmp_path.iterdir()) == []
    assert ex._config is None and dask.config.get("distributed.worker.preload") == preload
    assert preload != engine.LEAN_CLUSTER["distributed.worker.preload"]
