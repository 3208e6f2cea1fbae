"""The table FMU (fmus/table/): a CSV time table played as the outputs y1..y16, linear
(numpy.interp's arithmetic) or held, held before the first and after the last row, a repeated
time a step; each refusal one line naming the file and line; FMI 2.0 and 3.0, valid for FMPy,
FMU states that read the table again."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import session_fmus
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.fmi import FmuInitError, FmuInstance
from cosim.fmi.cache import extracted

OUT = [f"y{k}" for k in range(1, 17)]


@pytest.fixture(scope="module")
def fmus():
    """The FMI 2.0 and the FMI 3.0 table FMU."""
    return tuple(session_fmus(["table"], fmi_version=v)["table"] for v in (2, 3))


@pytest.fixture
def fmu(fmus):
    return fmus[0]


def write(tmp_path, text: str, name: str = "table.csv") -> str:
    path = tmp_path / name
    path.write_bytes(text.encode())
    return str(path)


def csv(times, columns, names=None) -> str:
    """A CSV text: a header (time first), then one row per time."""
    names = names or [f"c{k}" for k in range(1, len(columns) + 1)]
    rows = [",".join(["time", *names])]
    rows += [",".join(repr(float(x)) for x in (t, *(c[i] for c in columns)))
             for i, t in enumerate(times)]  # fmt: skip
    return "\n".join(rows) + "\n"


def play(path, parameters, steps, start_time=0.0):
    """The times (the start, then each step's end) and the values of y1..y16 and n_columns."""
    times, values = [], []
    with FmuInstance(path, "table", parameters, start_time=start_time) as f:
        for h in [None, *steps]:
            if h is not None:
                f.step(h, {})
            times.append(f.time)
            values.append(f.get([*OUT, "n_columns"]))
    return np.array(times), np.array(values)


def knots_far(t, times, distance=1e-8):
    return np.min(np.abs(t[:, None] - np.asarray(times)[None, :]), axis=1) > distance


# ------------------------------------------------------------------ playing


def test_linear_matches_numpy_interp(fmu, tmp_path):
    """At many (irregular) communication points, before the first row, between the rows and
    after the last: numpy.interp, bit for bit away from the rows' times (within the slack of a
    row's time, the next segment: equal up to rounding)."""
    rng = np.random.default_rng(3)
    times = np.concatenate([[0.2], 0.2 + np.cumsum(rng.uniform(0.05, 0.4, 11))])
    columns = [rng.normal(size=len(times)) * 10**k for k in range(3)]
    path = write(tmp_path, csv(times, columns))
    steps = rng.uniform(0.001, 0.03, 300)
    t, y = play(fmu, {"file": path}, steps)
    assert t[0] == 0.0 and t[-1] > times[-1] + 0.5
    assert np.all(y[:, 16] == 3)  # n_columns
    assert np.all(y[:, 3:16] == 0.0)  # outputs beyond the table's columns
    far = knots_far(t, times)
    assert far.sum() > 250
    for k, c in enumerate(columns):
        expected = np.interp(t, times, c)
        assert np.array_equal(y[far, k], expected[far])
        np.testing.assert_allclose(y[:, k], expected, rtol=1e-12, atol=1e-12 * 10**k)


def test_hold_is_the_last_row_at_or_before_t(fmu, tmp_path):
    times = [0.0, 0.25, 0.5, 1.25, 2.0]
    a = [1.0, -2.0, 3.5, 7.0, -1.0]
    path = write(tmp_path, csv(times, [a]))
    t, y = play(fmu, {"file": path, "interpolation": "hold"}, [0.125] * 20)
    i = np.searchsorted(times, t, side="right") - 1
    assert np.array_equal(y[:, 0], np.asarray(a)[i])
    assert y[np.flatnonzero(t == 0.25)[0], 0] == -2.0  # at a row's time: that row


def test_a_row_time_is_met_by_accumulated_steps(fmu, tmp_path):
    """Ten steps of 0.1 s end at 0.9999999999999999 s: the row at 1 s is reached there (the
    slack 1e-9 (1 + |t|) s of the FMI layer's stopTime check)."""
    path = write(tmp_path, "time,a\n0,0\n1,1\n1,5\n2,5\n")
    t, y = play(fmu, {"file": path, "interpolation": "hold"}, [0.1] * 10)
    assert t[-1] == sum([0.1] * 10) < 1.0
    assert y[-1, 0] == 5.0 and y[-2, 0] == 0.0


@pytest.mark.parametrize("interpolation", ["linear", "hold"])
def test_before_the_first_and_after_the_last_row_the_values_are_held(fmu, tmp_path, interpolation):
    path = write(tmp_path, "time,a,b\n1,2,-3\n1.5,4,0\n2,6,3\n")
    t, y = play(fmu, {"file": path, "interpolation": interpolation}, [0.25] * 16)
    assert np.all(y[t < 1.0, :2] == [2.0, -3.0])
    assert np.all(y[t >= 2.0, :2] == [6.0, 3.0]) and t[-1] == 4.0
    # at the start time too (outputs computed at the initialisation)
    for start, row in ((0.5, [2.0, -3.0]), (7.0, [6.0, 3.0])):
        _, y = play(fmu, {"file": path, "interpolation": interpolation}, [], start_time=start)
        assert list(y[0, :2]) == row


def test_a_repeated_time_is_a_step_the_later_row_wins(fmu, tmp_path):
    path = write(tmp_path, "time,a\n0,0\n1,1\n1,5\n2,7\n")
    t, y = play(fmu, {"file": path}, [0.5, 0.499, 0.001, 0.5, 0.5])
    assert list(t) == pytest.approx([0.0, 0.5, 0.999, 1.0, 1.5, 2.0], abs=1e-12)
    assert list(y[:, 0]) == pytest.approx([0.0, 0.5, 0.999, 5.0, 6.0, 7.0], rel=1e-12)
    t, y = play(fmu, {"file": path, "interpolation": "hold"}, [0.5, 0.499, 0.001, 0.5, 0.5])
    assert list(y[:, 0]) == [0.0, 0.0, 0.0, 5.0, 5.0, 7.0]


def test_n_columns_sixteen_columns_and_no_file(fmu, tmp_path):
    cols = [[float(k), float(10 * k)] for k in range(1, 17)]
    path = write(tmp_path, csv([0.0, 1.0], cols))
    _, y = play(fmu, {"file": path}, [0.5])
    assert y[0, 16] == 16 and list(y[0, :16]) == [float(k) for k in range(1, 17)]
    assert list(y[1, :16]) == [5.5 * k for k in range(1, 17)]
    _, y = play(fmu, {}, [0.5])  # the default: no table, every output 0
    assert np.all(y == 0.0)


def test_csv_dialect_quotes_crlf_bom_blank_lines_text_and_relative_path(fmu, tmp_path, monkeypatch):
    text = '\ufeff"time" , "speed, m/s","say ""hi"""\r\n\r\n0, 1.5 ,-2\r\n2,3.5,"2"\r\n\r\n'
    write(tmp_path, text, "dialect.csv")
    monkeypatch.chdir(tmp_path)
    for source in ("dialect.csv", text):  # a relative path (to the working directory), the text
        _, y = play(fmu, {"file": source}, [1.0, 1.0])
        assert y[:, 16].tolist() == [2, 2, 2]
        assert y[:, 0].tolist() == [1.5, 2.5, 3.5] and y[:, 1].tolist() == [-2.0, 0.0, 2.0]


# ------------------------------------------------------------------ refusals


@pytest.mark.parametrize(
    "text, params, message",
    [
        (None, {"file": "/no/such/table.csv"}, "table: no file '/no/such/table.csv'"),
        ("time,a\n", {}, "table: {file}: no data rows"),
        ("", {}, "table: {file}: no data rows"),
        ("time,a,b\n0,1,2\n1,2,x3\n", {}, "table: {file}:3: column 3: not a number: 'x3'"),
        ("time,a\n0,1\n\n,2\n", {}, "table: {file}:4: column 1: not a number: ''"),
        ("time,a\n0,1\n1,inf\n", {}, "table: {file}:3: column 2: not a finite number: 'inf'"),
        (
            "time,a\n0,1\n2,2\n1,3\n",
            {},
            "table: {file}:4: time 1.0 is not after the previous "
            "row's 2.0 (times must increase; a time may repeat once, for a step)",
        ),
        (
            "time,a\n0,1\n1,2\n1,3\n1,4\n",
            {},
            "table: {file}:5: time 1.0 is not after the previous row's 1.0",
        ),
        (
            "time," + ",".join(f"c{k}" for k in range(17)) + "\n" + ",".join(["0"] * 18) + "\n",
            {},
            "table: {file}:1: 17 data columns after the time column, more than the 16 "
            "outputs y1..y16 (at most 16 data columns)",
        ),
        (
            "time,a\n0,1\n",
            {"interpolation": "cubic"},
            "table: interpolation must be one of linear, hold, got 'cubic'",
        ),
        ("time,a,b\n0,1\n", {}, "table: {file}:2: 2 fields, the header has 3"),
        ("0,1\n1,2\n", {}, "table: {file}:1: the first line must be the header"),
        ("time\n0\n", {}, "table: {file}:1: the header names no data column"),
        ('time,"a\n0,1\n', {}, "table: {file}:1: column 2: a quote is not closed on its line"),
    ],
)
def test_each_refusal_is_one_line_of_the_initialisation_error(fmu, tmp_path, text, params, message):
    params = dict(params)
    if text is not None:
        params["file"] = write(tmp_path, text)
    message = message.format(file=params["file"])
    with pytest.raises(FmuInitError) as err:
        FmuInstance(fmu, "table", params)
    assert message in str(err.value)
    assert len([s for s in str(err.value).splitlines() if "table: " in s]) == 1  # one line


# ------------------------------------------------------------------ FMPy, FMI 3.0, FMU states


def test_both_fmus_validate_and_fmi3_plays_in_fmpy(fmus, tmp_path):
    """fmpy.validate_fmu finds no problem in either FMU; FMI 3.0 under simulate_fmu plays
    the table as numpy.interp (and as the FMI 2.0 FMU, bit for bit)."""
    for path in fmus:
        assert validate_fmu(str(path)) == []
    md = read_model_description(str(fmus[1]))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "table"
    times, a = [0.0, 0.3, 0.7, 1.0], [0.0, 3.0, -1.0, 2.0]
    path = write(tmp_path, csv(times, [a]))
    runs = [simulate_fmu(str(p), start_values={"file": path}, stop_time=1.2, step_size=0.01,
                         output_interval=0.01, output=["y1", "y2", "n_columns"])
            for p in fmus]  # fmt: skip
    r3 = runs[1]
    assert len(r3) == 121 and np.all(r3["n_columns"] == 1) and np.all(r3["y2"] == 0.0)
    np.testing.assert_allclose(r3["y1"], np.interp(r3["time"], times, a), rtol=1e-12,
                               atol=1e-12)  # fmt: skip
    assert np.array_equal(runs[0]["y1"], r3["y1"])


def _slave(path, file_value):
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(extracted(path)), modelIdentifier="table",
                    instanceName="t")  # fmt: skip
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setString([vr["file"]], [file_value])
    fmu.exitInitializationMode()
    return fmu, vr


def test_fmu_state_reads_the_table_again_and_refuses_a_changed_file(fmu, tmp_path):
    from fmpy.fmi1 import FMICallException

    path = write(tmp_path, "time,a\n0,0\n1,10\n")
    slave, vr = _slave(fmu, path)
    try:
        slave.doStep(0.0, 0.25)
        state = slave.getFMUstate()
        slave.doStep(0.25, 0.25)
        after = slave.getReal([vr["y1"]])
        slave.setFMUstate(state)
        assert slave.getReal([vr["y1"]]) == [2.5]  # the outputs of the state
        slave.doStep(0.25, 0.25)
        assert slave.getReal([vr["y1"]]) == after == [5.0]
        write(tmp_path, "time,a\n0,0\n1,20\n")  # the file changes: the state is refused
        with pytest.raises(FMICallException):
            slave.setFMUstate(state)
        slave.freeFMUstate(state)
    finally:
        slave.freeInstance()
