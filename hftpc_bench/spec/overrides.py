"""Command-line overrides of a scenario's settings (--qp-solver, --sdp-solver, --horizon,
--controller, --compare, --steps), validated like the file's own values.

A settings override applies by field name to every controller whose Settings has that field
(--qp-solver: qp-mpc and robust-qp-mpc today; --sdp-solver: hftpc and hftpc-offline)."""

from __future__ import annotations

from typing import Any

from hftpc_bench.errors import InputError, UnknownNameError
from hftpc_bench.model.records import Scenario, with_settings
from hftpc_bench.spec.messages import schema_check
from hftpc_bench.spec.schema import ScenarioIn


def override_field(sc: Scenario, field: str, value: Any, key: str) -> Scenario:
    """`field` set to `value` in every controller's Settings that has it, each checked by
    its own schema field (the file's limits)."""
    for name, settings in sc.controller_settings.items():
        if field in type(settings).model_fields:
            schema_check(type(settings), field, value, key)
            sc = with_settings(sc, name, **{field: value})
    return sc


def override_settings(sc: Scenario, *, qp_solver: str | None = None,
                      sdp_solver: str | None = None, horizon: int | None = None,
                      controllers: list[str] | None = None, steps: int | None = None,
                      compare: str | None = None) -> Scenario:
    """Command-line overrides, validated like the file's own values (UnknownNameError)."""
    from hftpc_bench.backends.qp import check_qp_solver
    from hftpc_bench.backends.sdp import check_sdp_solver
    from hftpc_bench.controllers.registry import check_name

    for name in controllers or ():
        check_name(sc, name, key="--controller")
    if qp_solver is not None:
        try:
            name = check_qp_solver(qp_solver)
        except InputError as exc:  # name the option the user typed
            raise UnknownNameError(exc.detail, key="--qp-solver") from None
        sc = override_field(sc, "qp_solver", name, "--qp-solver")
    if sdp_solver is not None:
        try:
            name = check_sdp_solver(sdp_solver)
        except InputError as exc:
            raise UnknownNameError(exc.detail, key="--sdp-solver") from None
        sc = override_field(sc, "sdp_solver", name, "--sdp-solver")
    if horizon is not None:
        if horizon < 1:
            raise InputError("the horizon must be >= 1", key="--horizon")
        sc = override_field(sc, "horizon", int(horizon), "--horizon")
    if compare is not None:
        sc = override_compare(sc, compare, controllers)
    if steps is not None and steps < 1:
        raise InputError("--steps must be >= 1", key="--steps")
    if steps is not None:
        schema_check(ScenarioIn, "steps", steps, "--steps")
    return sc


def override_compare(sc: Scenario, text: str, controllers: list[str] | None = None,
                     key: str = "--compare") -> Scenario:
    """`sc` comparing `text`'s "SUBJECT,REFERENCE": both known (a registered controller or
    a variant label) and run (`controllers`, else the scenario's `controllers.run`)."""
    from dataclasses import replace

    from hftpc_bench.controllers.registry import check_name
    from hftpc_bench.evaluation.comparison import parse_compare

    try:
        pair = parse_compare(text)
    except ValueError as exc:
        raise InputError(str(exc), key=key) from None
    run = list(controllers or sc.controllers)
    for name in pair.names:
        check_name(sc, name, key=key)
        if name not in run:
            raise InputError(f"'{name}' is not run ({', '.join(run)}); add --controller "
                             f"{name} or compare two controllers that run", key=key)
    return replace(sc, compare=pair.names)
