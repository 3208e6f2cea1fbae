"""The crane's payload mass is tunable: ``crane_payload_change`` takes on 1.5 kg mid-move.

Physics checked against the model's own equations (fmus/crane/crane.c), not against numbers:
with the rail and cart accelerations imposed (mode 0) the payload's motion does not depend on
its mass, so every motion signal equals crane_smooth's bit for bit; the drive forces are
F = M X'' + b X' + m p'' (M the driven masses, b the friction), so after the change the
difference to crane_smooth's force is (m2 - m1) / m1 times crane_smooth's payload share
F - M X'' - b X' (before it, nothing differs); the payload's energy scales with m.
"""

from __future__ import annotations

import numpy as np
import pytest

import cosim

EXTRA = ("crane.force_x", "crane.force_y", "crane.ax_rail", "crane.vx_rail", "crane.ay_cart",
         "crane.vy_cart")  # fmt: skip
M1, M2, AT = 1.0, 2.5, 2.0  # kg, kg, s: the shipped scenario's payload and event


@pytest.fixture(scope="module")
def runs():
    changed = cosim.simulate("crane_payload_change", backend="native")
    plain = cosim.simulate("crane_smooth", backend="native", record=EXTRA)
    return changed, plain


def test_the_change_fired_once_and_the_motion_is_crane_smooths(runs):
    changed, plain = runs
    assert [(t, name) for t, name, _ in changed.events] == [(AT, "payload taken on")]
    np.testing.assert_array_equal(changed.time, plain.time)
    for name in ("crane.alpha", "crane.beta", "crane.payload_x", "crane.payload_y",
                 "crane.x_rail", "crane.y_cart", "crane.vx_rail", "crane.ax_rail"):  # fmt: skip
        np.testing.assert_array_equal(changed[name], plain[name], err_msg=name)


def test_forces_and_energy_take_the_new_mass_from_the_event_on(runs):
    from cosim.models.crane import CraneParams

    changed, plain = runs
    p = CraneParams()
    t = changed.time
    before, after = t < AT, t > AT + 1e-9
    rail, cart = p.rail_mass + p.cart_mass, p.cart_mass
    for force, driven, acc, vel, friction in (
        ("crane.force_x", rail, "crane.ax_rail", "crane.vx_rail", p.friction_x),
        ("crane.force_y", cart, "crane.ay_cart", "crane.vy_cart", p.friction_y),
    ):
        np.testing.assert_array_equal(changed[force][before], plain[force][before])
        payload_share = plain[force] - driven * plain[acc] - friction * plain[vel]  # m1 p''
        expected = plain[force] + (M2 - M1) / M1 * payload_share
        assert np.abs(payload_share[after]).max() > 0.05  # the move is under way: it matters
        np.testing.assert_allclose(changed[force][after], expected[after], rtol=1e-9,
                                   atol=1e-9 * np.abs(plain[force]).max())  # fmt: skip
    np.testing.assert_allclose(changed["crane.energy"][after],
                               M2 / M1 * plain["crane.energy"][after], rtol=1e-12)  # fmt: skip
    np.testing.assert_array_equal(changed["crane.energy"][before], plain["crane.energy"][before])


def test_a_payload_mass_that_is_not_positive_stops_the_run_in_one_line(tmp_path):
    from cosim.spec.scenario import shipped_scenarios

    text = shipped_scenarios()["crane_payload_change"].read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('"crane.payload_mass" = 2.5', '"crane.payload_mass" = -1.0'))
    with pytest.raises(cosim.SimulationError) as err:
        cosim.simulate(bad, backend="native", out=tmp_path / "out")
    line = str(err.value)
    assert "payload_mass" in line and "\n" not in line, line
    kept = err.value.result
    assert kept is not None and kept.time[-1] == pytest.approx(AT, abs=2e-3)  # what was done
