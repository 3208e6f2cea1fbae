"""Runs, flights and live signals in the viewers robotics people use: MCAP files (Foxglove,
PlotJuggler, ROS 2) and a live Foxglove WebSocket server.

- :mod:`cosim.viewers.content`: what a run's file holds (topics, frames, the 3D scene), from its
  columns and ``run.json``: the same for a file, a bag and the live server.
- :mod:`cosim.viewers.mcapfile`: the MCAP file, written with Foxglove's SDK (``cosim run
  --format mcap`` streams one; ``cosim export mcap`` writes one for a folder), and read back.
- :mod:`cosim.viewers.ros2`: the same data as ROS 2 messages in a ROS 2 bag (``--profile ros2``).
- :mod:`cosim.viewers.live`: the zenoh bus bridged to a Foxglove WebSocket server.

The packages (``foxglove-sdk``, ``mcap``, ``rosbags``) are the optional extra ``[mcap]``;
without them every entry point says so in one line (:class:`MissingExtra`). See docs/mcap.md.
"""

from __future__ import annotations

from cosim._extras import MissingExtra, hint
from cosim._extras import need as _need

__all__ = ["EXTRA_HINT", "MissingExtra", "need"]

EXTRA_HINT = hint("mcap")


def need(module: str, package: str):
    """``importlib.import_module(module)``, or :class:`MissingExtra` naming ``package`` and the
    ``[mcap]`` extra (:func:`cosim._extras.need`)."""
    return _need(module, "mcap", package)
