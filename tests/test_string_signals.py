"""String signals: a String output into a String input, recorded Strings (cosim.run.strings).

The stair test model's ``label`` ("step N", N its Integer ``counter``) drives the feedthrough
model's ``string_in`` while ``counter`` drives its ``int32_in``: whatever the coupling, the
backend and the FMI version, the String that comes out must be the text of the Integer that
comes out in the same row — Strings keep the numbers' timing (t_k under Jacobi and ``~>``,
t_k+1 from an earlier Gauss-Seidel level) — and the recorded Strings survive the run folder.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_test_fmu

import cosim
from cosim.results import load_run
from cosim.spec.build import scenario


@pytest.fixture(scope="module")
def tfmus(tmp_path_factory):
    return {(m, v): shared_test_fmu(tmp_path_factory, m, v) for m in ("stair", "feedthrough")
            for v in (2, 3)}  # fmt: skip


def _chain(tfmus, version: int, coupling: str, arrow: str = "->"):
    return scenario(
        "labels",
        {"s": {"fmu": str(tfmus[("stair", version)])},
         "f": {"fmu": str(tfmus[("feedthrough", version)])}},
        [f"s.label {arrow} f.string_in", f"s.counter {arrow} f.int32_in"],
        step=0.25, stop_time=3.0, coupling=coupling,
        record=["s.label", "f.string_out", "f.int32_out"],
    )  # fmt: skip


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("coupling, arrow, lag", [("jacobi", "->", 1), ("gauss-seidel", "->", 0),
                                                  ("gauss-seidel", "~>", 1)])  # fmt: skip
def test_strings_keep_the_timing_of_the_numbers(tfmus, version, coupling, arrow, lag):
    sc = _chain(tfmus, version, coupling, arrow)
    rows = {}
    for backend in ("python", "native"):
        r = cosim.simulate(sc, backend=backend)
        assert r.ok, r.error
        out, ints, label = r["f.string_out"], r["f.int32_out"], r["s.label"]
        assert list(out) == [f"step {int(n)}" for n in ints]  # the same row as the number
        assert list(label) == [f"step {int(n)}" for n in r["s.counter"]]
        # the lag: what f gives at row k is what s gave at row k - lag
        assert list(out[lag:]) == list(label[: len(label) - lag])
        assert r.signals["f.string_out"] == ""
        rows[backend] = (list(out), r.record.strings)
    assert rows["python"] == rows["native"]


def test_recorded_strings_in_the_run_folder(tfmus, tmp_path):
    sc = _chain(tfmus, 2, "jacobi")
    r = cosim.simulate(sc, out=tmp_path / "run")
    text = (tmp_path / "run" / "strings.csv").read_text().splitlines()
    assert text[0] == "time,signal,value"
    assert "0,s.label,step 1" in text and "1,s.label,step 2" in text  # each change, time first
    back = load_run(tmp_path / "run")
    assert back.strings == r.record.strings
    np.testing.assert_array_equal(back.string_column("f.string_out"), r["f.string_out"])
    table = r.to_arrow()
    assert table.column("s.label").to_pylist() == list(r["s.label"])
    assert r.to_numpy()["s.label"][-1] == "step 4"  # the counter ticks at t = 1, 2, 3 s


def test_a_string_meets_only_a_string_and_stays_in_one_process(tfmus, tmp_path):
    bad = scenario("bad", {"s": {"fmu": str(tfmus[("stair", 2)])},
                           "f": {"fmu": str(tfmus[("feedthrough", 2)])}},
                   ["s.label -> f.int32_in"], stop_time=1.0, step=0.5)  # fmt: skip
    with pytest.raises(ValueError, match=r"type mismatch in 's.label -> f.int32_in': s.label is "
                                         r"String, f.int32_in is Integer \(a String connects"):
        cosim.simulate(bad)
    path = tmp_path / "labels.toml"
    path.write_text(_chain(tfmus, 2, "jacobi").to_toml())
    with pytest.raises(ValueError, match=r"String signals \(s.label -> f.string_in, s.label, "
                                         r"f.string_out\) run in one process"):
        cosim.simulate(path, distributed=True)


def test_strings_are_published_beside_the_numbers(tfmus):
    """On ``cosim/<run>/<component>/@text/<signal>``: time (<d) then UTF-8, when changed."""
    import struct
    import threading

    from conftest import wait_for

    from cosim.run import RunSession

    sc = _chain(tfmus, 2, "jacobi")
    got, lock = [], threading.Lock()

    def on_text(sample):
        data = bytes(sample.payload.to_bytes())
        with lock:
            got.append((str(sample.key_expr).split("/", 2)[2], struct.unpack("<d", data[:8])[0],
                        data[8:].decode("utf-8")))  # fmt: skip

    with RunSession(sc) as s:
        sub = s.bus().declare_subscriber("cosim/*/*/@text/*", on_text)
        r = s.run(publish_every=1, run_id="strings-pub")
        assert r.ok, r.error
        wait_for(lambda: ("s/@text/label", 3.0, "step 4") in got, timeout=30,
                 what="the last label published")  # fmt: skip
        sub.undeclare()
    labels = [(t, v) for key, t, v in got if key == "s/@text/label"]
    assert labels == [(0.0, "step 1"), (1.0, "step 2"), (2.0, "step 3"), (3.0, "step 4")]
    assert ("f/@text/string_out", 1.25, "step 2") in got  # one step after the label
