"""``[sweep.outputs] limits``: the cases within every limit counted and mapped (the tolerance
map), from a case table made here with known values; bad limits are one line."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.spec import ScenarioError
from cosim.sweep.report import tolerance_maps, within, within_lines
from cosim.sweep.spec import parse_sweep

AT, EFF = "events[0].at", "events[0].set.motor_3.efficiency"


def table():
    """A 3 x 4 grid: the error falls with the efficiency left and rises with the fault time;
    one case failed."""
    at, eff = np.meshgrid([5.0, 17.0, 29.0], [0.2, 0.5, 0.7, 0.9], indexing="ij")
    at, eff = at.ravel(), eff.ravel()
    err = (1.0 - eff) * (1.0 + at / 29.0)  # m
    status = np.array(["ok"] * len(at), dtype=object)
    status[0] = "failed"
    cols = {"case": np.arange(len(at)), AT: at, EFF: eff, "tracking_error_max_m": err,
            "status": status, "error": np.where(status == "ok", "", "boom")}  # fmt: skip
    meta = {"name": "t", "spec": {"method": "grid", "metrics": ["tracking_error_max_m"],
                                  "parameters": [{"name": AT}, {"name": EFF}],
                                  "limits": {"tracking_error_max_m": 0.5}},
            "runner": {"units": {AT: "s", EFF: "1"}}}  # fmt: skip
    return meta, cols


def test_the_cases_within_are_counted_per_row():
    meta, cols = table()
    inside = within(meta, cols)
    expected = (cols["status"] == "ok") & (cols["tracking_error_max_m"] <= 0.5)
    assert np.array_equal(inside, expected) and 0 < inside.sum() < len(inside) - 1
    text = "\n".join(within_lines(meta, cols))
    assert f"{int(expected.sum())} of 12 cases kept tracking error max [m] ≤ 0.5" in text
    # at 5 s: 0.9 keeps 0.1 * (1 + 5/29) = 0.117 m, 0.7 keeps 0.35 m, 0.5 is 0.586 m: outside
    assert "| 5 | 2 of 4 | 0.7; 0.9 |" in text
    assert "| 29 | 1 of 4 | 0.9 |" in text  # 0.7 at 29 s: 0.3 * 2 = 0.6 m


def test_the_map_is_drawn_for_a_two_parameter_grid(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meta, cols = table()
    files = tolerance_maps(meta, cols, tmp_path, plt)
    assert [f.name for f in files] == ["map_tracking_error_max_m.png"]
    assert files[0].stat().st_size > 1000
    meta["spec"]["parameters"].append({"name": "x"})  # three parameters: no map
    assert tolerance_maps(meta, cols, tmp_path, plt) == []
    assert within_lines({"spec": {"limits": {}}}, cols) == []


SWEEP = """
scenario = "quad_cube_motor_fault"
[sweep.parameters]
"events[0].at" = {{ values = [5.0, 17.0] }}
[sweep.outputs]
{limits}
"""


@pytest.mark.parametrize(
    ("limits", "message"),
    [('limits = { tracking_error_max_m = "half" }', "must be a table of metric ="),
     ("limits = 0.5", "must be a table of metric =")],
)  # fmt: skip
def test_bad_limits_are_one_line_at_their_line(tmp_path, limits, message):
    with pytest.raises(ScenarioError) as err:
        parse_sweep(SWEEP.format(limits=limits), tmp_path / "s.toml")
    text = str(err.value)
    assert message in text and text.startswith(f"{tmp_path / 's.toml'}:6:"), text


def test_a_limit_on_a_metric_the_sweep_lacks_is_refused_before_any_case(tmp_path):
    from cosim.sweep.runner import prepare

    spec = parse_sweep(SWEEP.format(limits="metrics = ['max_tilt_deg']\n"
                                    "limits = { tracking_error_max_m = 0.5 }"),
                       tmp_path / "s.toml")  # fmt: skip
    with pytest.raises(ScenarioError) as err:
        prepare(spec)
    assert "limit on 'tracking_error_max_m': not a metric of this sweep" in str(err.value)
