"""YAML scenario -> validated, frozen `Scenario`: the entry points, gathered from the modules
that do the work (schema.py, messages.py, build.py, build_model.py, build_world.py,
overrides.py, shipped.py)."""

from hftpc_bench.spec.build import load_scenario, load_scenario_text, scenario_from_doc
from hftpc_bench.spec.messages import schema_check
from hftpc_bench.spec.overrides import override_settings
from hftpc_bench.spec.schema import ScenarioIn, check_run_name
from hftpc_bench.spec.shipped import (
    resolve_shipped,
    shipped_names,
    shipped_root,
    shipped_scenarios,
)
from hftpc_bench.spec.yaml_source import format_path

__all__ = ["ScenarioIn", "check_run_name", "format_path", "load_scenario", "load_scenario_text",
           "override_settings", "resolve_shipped", "schema_check", "scenario_from_doc",
           "shipped_names", "shipped_root", "shipped_scenarios"]
