"""The Foxglove layouts shipped in docs/foxglove/ (``quad.json``, ``hexa.json``, ``crane.json``),
built with the SDK's layout classes (``foxglove.layouts``) on the topics of
:mod:`cosim.viewers.channels`: a 3D panel (world frame, following the vehicle: its scene, the
planned path, the reference and true poses), plots of the tracking error (``/tracking_error``),
the rotor speeds and the motor currents (a crane: its swing angles), and the run's log.

    .venv/bin/python -m cosim.viewers.layout docs/foxglove    # (re)writes the files

``tests/test_mcap.py`` checks that the shipped files are these layouts.
"""

from __future__ import annotations

import json
import pathlib
import sys

from cosim.viewers import need


def _plot(fl, title: str, paths: list[tuple[str, str]]):
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=v, label=label) for v, label in paths],
        show_legend=True, x_axis_val="timestamp"))  # fmt: skip


def _three_d(fl, follow: str):
    pose = fl.BaseRendererPoseTopicSettings
    topics = {"/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
              "/path": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
              "/pose/reference": pose(visible=True, type="arrow", color="#33cc33"),
              "/pose/truth": pose(visible=True, type="axis", axis_scale=0.3),
              "/pose/estimate": pose(visible=True, type="arrow", color="#ff9900")}  # fmt: skip
    return fl.ThreeDeePanel(title="3D (world ENU)", config=fl.ThreeDeeConfig(
        fixed_frame="world", follow_tf=follow, topics=topics))  # fmt: skip


def layouts() -> dict[str, object]:
    """``name -> foxglove.layouts.Layout``: ``quad``, ``hexa`` and ``crane``."""
    need("foxglove", "foxglove-sdk")
    import foxglove.layouts as fl

    error = [(f"/tracking_error.{k}", k) for k in ("norm", "x", "y", "z")]
    log = fl.LogPanel(title="log", config=fl.LogConfig(topic_to_render="/log"))
    out = {}
    for name, n in (("quad", 4), ("hexa", 6)):
        motors = [f"motor_{k}" for k in range(1, n + 1)]
        plots = fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=_plot(fl, "tracking error [m]", error)),
            fl.SplitItem(content=_plot(fl, "rotor speeds [rad/s]",
                                       [(f"/{m}.omega", m) for m in motors])),
            fl.SplitItem(content=_plot(fl, "motor currents [A]",
                                       [(f"/{m}.current", m) for m in motors])),
        ])  # fmt: skip
        out[name] = fl.Layout(content=fl.SplitContainer(direction="row", items=[
            fl.SplitItem(proportion=3, content=fl.SplitContainer(direction="column", items=[
                fl.SplitItem(proportion=3, content=_three_d(fl, "body")),
                fl.SplitItem(proportion=1, content=log)])),
            fl.SplitItem(proportion=2, content=plots)]))  # fmt: skip
    swing = [(f"/crane.{k}", k) for k in ("theta", "alpha", "beta")]
    plots = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=_plot(fl, "tracking error [m]", error)),
        fl.SplitItem(content=_plot(fl, "swing [rad]", swing)),
    ])  # fmt: skip
    out["crane"] = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=3, content=_three_d(fl, "trolley")),
            fl.SplitItem(proportion=1, content=log)])),
        fl.SplitItem(proportion=2, content=plots)]))  # fmt: skip
    return out


def layout_text(layout) -> str:
    """A layout as the file's text: the SDK's JSON, indented, one final newline."""
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    folder = pathlib.Path(argv[0] if argv else "docs/foxglove")
    folder.mkdir(parents=True, exist_ok=True)
    for name, layout in layouts().items():
        (folder / f"{name}.json").write_text(layout_text(layout))
        print(folder / f"{name}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
