"""What to run: scenarios as typed data, with ``file:line`` errors (no fmpy, no zenoh here)."""

from cosim.spec.bus import MODES, BusConfig
from cosim.spec.locator import KeyLocator, ScenarioError
from cosim.spec.scenario import (
    COUPLINGS,
    SUMMARY_ROLES,
    ComponentSpec,
    Connection,
    Scenario,
    load_scenario,
    order_levels,
    parse_scenario,
    resolve_scenario_path,
    shipped_scenarios,
    stepping_order,
)

__all__ = [
    "COUPLINGS",
    "MODES",
    "SUMMARY_ROLES",
    "BusConfig",
    "ComponentSpec",
    "Connection",
    "KeyLocator",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "order_levels",
    "parse_scenario",
    "resolve_scenario_path",
    "shipped_scenarios",
    "stepping_order",
]
