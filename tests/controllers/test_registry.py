"""The controller registry: the one list of controllers, each with its own Settings and
preview length; the scenario's settings mapping and the command-line overrides."""

from __future__ import annotations

import pickle

import pytest

from hftpc_bench.controllers.hftpc.settings import HFTPCSettings, OfflineSettings
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings, RobustQPSettings
from hftpc_bench.controllers.registry import (
    controller_names,
    default_settings,
    entry,
    preview_steps,
    register,
)
from hftpc_bench.errors import InputError, UnknownNameError
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.scenario import load_scenario, load_scenario_text, override_settings
from tests.conftest import SCENARIOS
from tests.scenario_text import MINIMAL

SHIPPED = {"hftpc": HFTPCSettings, "hftpc-offline": OfflineSettings, "qp-mpc": QPMPCSettings,
           "robust-qp-mpc": RobustQPSettings}


def test_the_shipped_controllers_and_their_settings_models() -> None:
    """The package's own four are registered, each with its Settings model (a plugin may
    add more: every other test reads the registry, not this list)."""
    names = controller_names()
    assert names == sorted(names) and set(SHIPPED) <= set(names)
    settings = default_settings()
    assert set(settings) == set(names)
    assert {n: type(settings[n]) for n in SHIPPED} == SHIPPED
    assert entry("qp-mpc").section_keys == ("qp-mpc", "qp_mpc")
    with pytest.raises(UnknownNameError, match="unknown controller 'qp-mcp' \\(did you mean"):
        entry("qp-mcp")


def test_replacing_a_name_needs_replace_true() -> None:
    original = entry("qp-mpc")
    with pytest.raises(InputError, match="registered already; pass replace=True"):
        register("qp-mpc", settings=QPMPCSettings)(original.factory)
    register("qp-mpc", settings=QPMPCSettings, aliases=("qp_mpc",), replace=True)(
        original.factory)
    assert entry("qp-mpc") == original
    with pytest.raises(InputError, match="ControllerSettings subclass"):
        register("x", settings=dict)  # type: ignore[arg-type]


def test_every_controller_gets_settings_defaults_for_the_unmentioned() -> None:
    sc = load_scenario_text(MINIMAL)
    assert set(sc.controller_settings) == set(controller_names())
    assert sc.settings_of("hftpc-offline") == OfflineSettings()
    with pytest.raises(UnknownNameError, match="no settings for controller 'lqr'"):
        sc.settings_of("lqr")
    with pytest.raises(TypeError):
        sc.controller_settings["qp-mpc"] = QPMPCSettings()  # type: ignore[index]
    assert pickle.loads(pickle.dumps(sc)).controller_settings == sc.controller_settings


def test_each_controller_sizes_its_own_preview() -> None:
    sc = load_scenario_text(MINIMAL)
    assert {n: preview_steps(sc, n) for n in SHIPPED} == {
        "hftpc": 20, "hftpc-offline": 0, "qp-mpc": 20, "robust-qp-mpc": 20}
    for name in controller_names():  # every registered one: its Settings' own length
        assert preview_steps(sc, name) == sc.settings_of(name).preview_steps() >= 0
    sc = with_settings(with_settings(sc, "qp-mpc", horizon=7), "hftpc", trajectory_window=5)
    assert preview_steps(sc, "qp-mpc") == 7 and preview_steps(sc, "hftpc") == 5
    assert preview_steps(sc, "robust-qp-mpc") == 20  # no longer follows qp-mpc's horizon
    assert preview_steps(sc, "an-injected-controller") == 0


def test_overrides_set_the_field_in_every_controller_that_has_it() -> None:
    sc = override_settings(load_scenario(SCENARIOS / "hybrid_arm.yaml"), horizon=9,
                           qp_solver="osqp", sdp_solver="scs")
    assert sc.settings_of("qp-mpc").horizon == sc.settings_of("robust-qp-mpc").horizon == 9
    assert sc.settings_of("qp-mpc").qp_solver == sc.settings_of("robust-qp-mpc").qp_solver
    assert sc.settings_of("hftpc").sdp_solver == sc.settings_of("hftpc-offline").sdp_solver
    assert sc.settings_of("hftpc").sdp_solver == "scs"
    assert sc.settings_of("hftpc").fallback_solver is None  # a field of another name
    with pytest.raises(InputError, match="the file's key 'horizon' has the same limit"):
        override_settings(sc, horizon=501)
    with pytest.raises(UnknownNameError, match="key '--controller'"):
        override_settings(sc, controllers=["nosuch"])


def test_decoupled_settings_keep_their_old_defaults() -> None:
    assert RobustQPSettings().reblend_tolerance == QPMPCSettings().reblend_tolerance
    assert OfflineSettings().compensate == HFTPCSettings().compensate
    assert (OfflineSettings().accept_certified_inaccurate
            == HFTPCSettings().accept_certified_inaccurate)
    text = MINIMAL + "controllers:\n  qp_mpc: {horizon: 5}\n"  # the underscore spelling
    assert load_scenario_text(text).settings_of("qp-mpc").horizon == 5


@pytest.mark.slow
def test_an_installed_entry_point_registers_its_controller(tmp_path) -> None:
    """The `hftpc_bench.controllers` entry-point group is read at discovery (a fresh process,
    its installed entry points replaced by one naming a module on sys.path)."""
    import subprocess
    import sys

    (tmp_path / "ep_controller.py").write_text(
        "from hftpc_bench.controllers.qp_mpc.controller import QPMPC\n"
        "from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings\n"
        "from hftpc_bench.controllers.registry import register\n\n"
        "@register('ep-qp-mpc', settings=QPMPCSettings)\n"
        "def build(scenario):\n"
        "    return QPMPC(scenario, settings=scenario.settings_of('ep-qp-mpc'))\n")
    code = (
        "import importlib.metadata as md, sys\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "real = md.entry_points\n"
        "def eps(**kw):\n"
        "    if kw.get('group') == 'hftpc_bench.controllers':\n"
        "        return [md.EntryPoint('ep', 'ep_controller', 'hftpc_bench.controllers')]\n"
        "    return real(**kw)\n"
        "md.entry_points = eps\n"
        "from hftpc_bench.controllers.registry import controller_names\n"
        "print(','.join(controller_names()))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    assert "ep-qp-mpc" in out.stdout.strip().split(",")


# ------------------------------------------------------------------ labelled variants

_VARIANTS = MINIMAL + """\
controllers:
  run: [qp-mpc, short]
  qp-mpc: {horizon: 9}
  short: {base: qp-mpc, horizon: 4, fault_accommodation: none}
"""


def test_a_variant_is_built_by_its_bases_factory_with_its_own_settings() -> None:
    from hftpc_bench.controllers.registry import controller_designs, make_controller

    sc = load_scenario_text(_VARIANTS)
    short, base = make_controller("short", sc), make_controller("qp-mpc", sc)
    assert type(short) is type(base)
    assert short.settings.horizon == 4 and base.settings.horizon == 9
    assert preview_steps(sc, "short") == 4 and preview_steps(sc, "qp-mpc") == 9
    designs = controller_designs(sc, ["qp-mpc", "short"])
    assert designs["short"]["base"] == "qp-mpc"
    assert designs["short"]["fault_accommodation"] == "none"
    assert designs["short"]["settings"] != designs["qp-mpc"]["settings"]  # the horizon


def test_the_command_line_names_labels_of_the_scenario() -> None:
    from hftpc_bench.controllers.registry import check_name

    sc = load_scenario_text(_VARIANTS)
    check_name(sc, "short")
    override_settings(sc, controllers=["short", "hftpc"])
    with pytest.raises(UnknownNameError, match="did you mean 'short'"):
        override_settings(sc, controllers=["shrot"])
    with pytest.raises(UnknownNameError):
        check_name(load_scenario_text(MINIMAL), "short")  # another scenario's label


def test_overrides_reach_variants() -> None:
    sc = override_settings(load_scenario_text(_VARIANTS), horizon=6)
    assert sc.settings_of("short").horizon == 6 and sc.settings_of("qp-mpc").horizon == 6
    assert sc.settings_of("short").fault_accommodation == "none"


def test_every_controller_has_fault_accommodation() -> None:
    for name, st in default_settings().items():
        assert st.fault_accommodation == "estimate", name


def test_design_notes_come_from_the_registry_entry_or_its_check() -> None:
    """`validate`'s notes: by default the built controller's info(); a registration may
    pass a cheaper `design_check` (a variant reaches its base's check with its settings)."""
    from hftpc_bench.controllers.registry import design_notes

    sc = load_scenario_text(_VARIANTS)
    assert design_notes(sc, "qp-mpc") == ()  # qp-mpc has no design-time notes
    original = entry("qp-mpc")
    seen = []

    def check(scenario):
        seen.append(scenario.settings_of("qp-mpc").horizon)
        return ["checked"]

    try:
        register("qp-mpc", settings=QPMPCSettings, aliases=("qp_mpc",), replace=True,
                 design_check=check)(original.factory)
        assert design_notes(sc, "short") == ("checked",) and seen == [4]  # short's horizon
        from hftpc_bench.controllers.design import design_notes as validate_notes

        assert validate_notes(sc) == ["qp-mpc: checked", "short: checked"]
    finally:
        register("qp-mpc", settings=QPMPCSettings, aliases=("qp_mpc",), replace=True)(
            original.factory)
    assert entry("qp-mpc") == original
