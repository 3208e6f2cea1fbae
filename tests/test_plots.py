"""The run plots (cosim.plots): which figures a run has, the envelope a line is drawn from
(every extreme kept, in time order), the plot worker (its figures those of the in-process
drawing; a worker that dies or is never used leaves nothing running; a file it cannot write is
one WriteFailure naming it)."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image

from cosim import plots
from cosim.results import RunRecord
from cosim.runfolder import WriteFailure


def _record(n: int = 5001) -> RunRecord:
    t = np.arange(n) * 1e-3
    cols = {
        "tr.x": np.sin(t), "tr.y": np.cos(t), "tr.z": t,
        "b.x": np.sin(t) + 1e-3, "b.y": np.cos(t), "b.z": t,
        "b.roll": 0.1 * np.sin(5 * t), "b.pitch": 0.1 * np.cos(5 * t),
        "m.omega": 700 + 50 * np.sin(20 * t), "m.current": 3 + np.cos(9 * t),
    }  # fmt: skip
    data = np.column_stack([t, *cols.values()])
    roles = {"reference": ["tr.x", "tr.y", "tr.z"], "flown": ["b.x", "b.y", "b.z"],
             "tilt": ["b.roll", "b.pitch"], "rotor_speed": ["m.omega"],
             "current": ["m.current", "not.recorded"]}  # fmt: skip
    return RunRecord("r", list(cols), data, steps_done=n - 1, scenario="s", summary_roles=roles)


def test_the_figures_follow_the_summary_roles():
    specs = plots.figures(_record())
    assert [s.file for s in specs] == [
        "trajectory.png",
        "tracking_error.png",
        "rotor_speeds.png",
        "currents.png",
        "attitude.png",
    ]
    assert specs[0].pairs == (("tr.x", "b.x"), ("tr.y", "b.y"), ("tr.z", "b.z"))
    assert specs[3].columns == ("m.current",)  # a role's column the run lacks is left out
    assert specs[4].degrees
    one_row = _record(1)
    assert plots.figures(one_row) == []


@settings(max_examples=60, deadline=None)
@given(y=arrays(np.float64, st.integers(1, 3000),
                elements=st.floats(-1e6, 1e6) | st.just(float("nan"))),
       buckets=st.integers(1, 40))  # fmt: skip
def test_the_envelope_keeps_every_extreme_in_time_order(y, buckets):
    t = np.arange(len(y), dtype=np.float64)
    te, ye = plots.envelope(t, y, buckets)
    assert np.all(np.diff(te) > 0)  # a subset of the samples, in time order
    idx = te.astype(int)
    np.testing.assert_array_equal(ye, y[idx])
    assert idx[0] == 0 and idx[-1] == len(y) - 1
    if len(y) <= 2 * buckets:
        assert len(idx) == len(y)
        return
    size = -(-len(y) // buckets)
    assert len(idx) <= 2 * (len(y) // size) + size + 2 + np.isnan(y).sum()
    for a in range(0, len(y), size):  # each bucket's smallest and largest sample are kept
        seg = y[a : a + size]
        kept = ye[(idx >= a) & (idx < a + size)]
        if np.isnan(seg).all():
            assert np.isnan(kept).any()
            continue
        assert np.nanmin(kept) == np.nanmin(seg) and np.nanmax(kept) == np.nanmax(seg)
        if np.isnan(seg).any():
            assert np.isnan(kept).any()  # a gap stays a gap


def test_the_worker_draws_what_this_process_draws(tmp_path):
    rd = _record()
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    drawn = plots.plot_all(rd, here)
    with plots.PlotWorkers(n=2) as workers:
        pid = workers.proc.pid
        got = workers.plot(rd, there)
    assert [p.name for p in got] == [p.name for p in drawn]
    for a, b in zip(drawn, got, strict=True):
        with Image.open(a) as ia, Image.open(b) as ib:
            assert ia.size == ib.size
            assert np.array_equal(np.asarray(ia), np.asarray(ib)), a.name
    assert _gone(pid)


def test_a_worker_that_dies_leaves_its_figures_to_this_process(tmp_path):
    rd = _record()
    with plots.PlotWorkers(n=2) as workers:
        os.kill(workers.proc.pid, signal.SIGKILL)
        got = workers.plot(rd, tmp_path)
    assert sorted(p.name for p in got) == sorted(s.file for s in plots.figures(rd))
    assert all(p.is_file() for p in got)


def test_a_worker_without_a_job_ends_at_end_of_file():
    workers = plots.PlotWorkers(n=2)
    workers.close()
    assert workers.proc.wait(timeout=120) == 0


def test_a_figure_the_worker_cannot_write_is_one_write_failure(tmp_path):
    rd = _record()
    (tmp_path / "currents.png").mkdir()  # a folder where the file should go
    with plots.PlotWorkers(n=2) as workers, pytest.raises(WriteFailure) as info:
        workers.plot(rd, tmp_path)
    assert "currents.png" in str(info.value)


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


UNIT = r"\[[^\]]+\]$"  # a label ends in its unit: "rotor speed [rad/s]"


def _texts(ax) -> tuple[list, list]:
    """The axis labels and title of ``ax`` (non-empty), and its visible tick labels."""
    axes = [ax.xaxis, ax.yaxis, *([ax.zaxis] if hasattr(ax, "zaxis") else [])]
    labels = [a.label for a in axes] + [ax.title]
    ticks = []
    for a in axes:  # the drawn ones: inside the view (matplotlib keeps one tick beyond)
        lo, hi = sorted(a.get_view_interval())
        slack = 1e-9 * (hi - lo)
        ticks += [k.label1 for k in a.get_major_ticks()
                  if lo - slack <= k.get_loc() <= hi + slack and k.label1.get_visible()]
    return [x for x in labels if x.get_text()], [x for x in ticks if x.get_text()]


def _check_figure(fig, name: str) -> None:
    """Every axes names its quantities with units (a panel whose time axis is shared with the
    one below may leave its own x axis bare); no axis label or title overlaps another text
    of the figure (labels, titles, tick labels); every text drawn (those, the legends', the
    axes' offsets and event marks) lies inside the figure: nothing clipped at its edges."""
    import re

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    labels, others, rest = [], [], []
    for ax in fig.axes:
        own_labels, ticks = _texts(ax)
        legend = ax.get_legend()
        rest += [*(legend.get_texts() if legend is not None else []), *ax.texts]
        axes = [ax.xaxis, ax.yaxis, *([ax.zaxis] if hasattr(ax, "zaxis") else [])]
        rest += [a.offsetText for a in axes if a.offsetText.get_visible()]
        assert re.search(UNIT, ax.yaxis.label.get_text()), (name, ax.yaxis.label.get_text())
        if hasattr(ax, "zaxis"):
            for axis in (ax.xaxis, ax.zaxis):
                assert re.search(UNIT, axis.label.get_text()), (name, axis.label.get_text())
        else:
            xlabel = ax.xaxis.label.get_text()
            bare = not any(t.get_visible() and t.get_text() for t in ax.get_xticklabels())
            assert re.search(UNIT, xlabel) or bare, (name, xlabel)
        labels += own_labels
        others += ticks
    if fig._suptitle is not None:
        labels.append(fig._suptitle)
    boxes = [(t, t.get_window_extent(renderer).shrunk(0.98, 0.9)) for t in labels + others]
    for i, (text, box) in enumerate(boxes[: len(labels)]):
        for other, obox in boxes[i + 1 :]:
            assert not box.overlaps(obox), (name, text.get_text(), other.get_text())
    width, height = fig.canvas.get_width_height()
    for text in labels + others + rest:
        if not text.get_text():
            continue
        box = text.get_window_extent(renderer)
        assert box.x0 >= -0.5 and box.y0 >= -0.5, (name, text.get_text(), box.bounds)
        assert box.x1 <= width + 0.5 and box.y1 <= height + 0.5, (name, text.get_text(), box)


def _crane_record(n: int = 3001) -> RunRecord:
    t = np.arange(n) * 1e-3
    cols = {"tr.x": t / 3, "tr.y": t / 5, "c.x_rail": t / 3 - 1e-3, "c.y_cart": t / 5,
            "c.theta": 0.05 * np.sin(3 * t)}  # fmt: skip
    roles = {"reference": ["tr.x", "tr.y"], "flown": ["c.x_rail", "c.y_cart"],
             "swing": ["c.theta"]}  # fmt: skip
    return RunRecord("c", list(cols), np.column_stack([t, *cols.values()]), steps_done=n - 1,
                     scenario="crane", summary_roles=roles)  # fmt: skip


def _wide_record(n: int = 2001) -> RunRecord:
    """The quad's roles with two events marked and its signals' tick labels wide: negative,
    six digits (the widest the default formatter writes before it takes an offset)."""
    rd = _record(n)
    rows = rd.rows.copy()
    rows[:, 7:] = -123456.0 + 1e3 * rows[:, 7:]  # the columns after the positions
    wide = RunRecord("w", rd.columns, rows, steps_done=n - 1, scenario="wide",
                     summary_roles=rd.meta["summary_roles"])  # fmt: skip
    wide.events = [{"time": 0.5, "event": "gust", "what": ""},
                   {"time": 1.5, "event": "motor_fault", "what": ""}]  # fmt: skip
    return wide


def test_every_plot_names_its_quantities_and_units_and_no_labels_overlap():
    """Each figure of a run (3-D quad, crane, wide tick labels with events), and `cosim
    plan`'s profile and mission plots, rendered: the axes' labels are quantities with units,
    no label sits on another, nothing is clipped at the figure's edges."""
    from cosim.commands.plan import mission_figure, profile_figure
    from cosim.trajectory import Limits, plan

    seen = []
    for rd in (_record(), _crane_record(), _wide_record()):
        t = rd.rows[:, 0]
        for spec in plots.figures(rd):
            _check_figure(plots.render(spec, t, plots._columns(rd, spec)), spec.file)
            seen.append(spec.file)
    assert {"trajectory.png", "tracking_error.png", "rotor_speeds.png", "currents.png",
            "attitude.png", "swing.png"} <= set(seen)  # fmt: skip
    profile = plan(1.0, Limits(velocity=1.0, acceleration=2.0, jerk=10.0), period=0.25)
    _check_figure(profile_figure(profile, "smooth"), "plan --plot")
    from cosim.trajectory.missions import cube_mission

    _check_figure(mission_figure(cube_mission(), "mission cube"), "plan --mission --plot")


def _chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    """The chunks of a PNG file, each one's CRC checked."""
    import struct
    import zlib

    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    out, at = [], 8
    while at < len(data):
        (size,) = struct.unpack(">I", data[at : at + 4])
        kind, body = data[at + 4 : at + 8], data[at + 8 : at + 8 + size]
        (crc,) = struct.unpack(">I", data[at + 8 + size : at + 12 + size])
        assert crc == zlib.crc32(kind + body), kind
        out.append((kind, body))
        at += 12 + size
    return out


@pytest.mark.parametrize("channels", [3, 4])
def test_a_png_holds_the_pixels_its_resolution_and_text(tmp_path, channels):
    rng = np.random.default_rng(channels)
    rgba = rng.integers(0, 256, (37, 53, 4), dtype=np.uint8)
    rgba[:, ::7] = 255  # runs of one value, as a plot has
    pixels = rgba[..., :channels]  # RGB: a strided view, as of the canvas's buffer
    path = tmp_path / "p.png"
    plots.write_png(path, pixels, 110, {"Software": "cosim test"})
    kinds = [k for k, _ in _chunks(path.read_bytes())]
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND" and b"IDAT" in kinds
    with Image.open(path) as im:
        assert im.mode == ("RGB" if channels == 3 else "RGBA")
        assert im.info["Software"] == "cosim test"
        assert im.info["dpi"] == pytest.approx((110, 110), abs=0.01)
        np.testing.assert_array_equal(np.asarray(im), pixels)


def test_a_drawn_figure_is_its_canvas_pixels(tmp_path):
    """draw() writes what the Agg canvas holds, opaque figures as RGB."""
    rd = _record(1001)
    spec = plots.figures(rd)[2]
    t = rd.rows[:, 0]
    path = plots.draw(spec, t, plots._columns(rd, spec), tmp_path)
    fig = plots.render(spec, t, plots._columns(rd, spec))
    fig.canvas.draw()
    canvas = np.asarray(fig.canvas.buffer_rgba())
    with Image.open(path) as im:
        assert im.mode == "RGB" and im.size == fig.canvas.get_width_height()
        np.testing.assert_array_equal(np.asarray(im), canvas[..., :3])


@pytest.mark.parametrize("scale, offset", [(1.0, -12.0), (1.0, -123.0), (1e-3, -1e-3)])
def test_the_3d_view_clears_its_labels_of_wide_tick_labels(scale, offset):
    """Positions away from the origin or small (tick labels of 5 to 8 characters): the 3-D
    view's axis labels stay clear of its tick labels, inside the figure."""
    rd = _record(2001)
    rows = rd.rows.copy()
    rows[:, 1:7] = offset + scale * rows[:, 1:7]  # the positions
    moved = RunRecord("m", rd.columns, rows, steps_done=2000, scenario="moved",
                      summary_roles=rd.meta["summary_roles"])  # fmt: skip
    spec = plots.figures(moved)[0]
    assert spec.file == "trajectory.png"
    _check_figure(plots.render(spec, rows[:, 0], plots._columns(moved, spec)), spec.file)
