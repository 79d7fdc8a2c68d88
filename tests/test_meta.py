"""Rules about the public surface, checked over every module.

* Every public function documents each of its parameters: its name appears, as a word, in
  the function's docstring. "Public" means named in ``mmctrl.__all__`` or in the
  ``__all__`` of a module whose dotted name has no part beginning with ``_``.
* An unknown keyword is refused wherever a table or keywords configure something: scenario
  keys (in a file and by ``--set``), controller parameters (TOML tables and
  ``make_controller`` keywords), study tables, sweep keys.
"""

from __future__ import annotations

import copy
import importlib
import inspect
import pkgutil
import re
from collections.abc import Callable, Iterator
from typing import Any

import pytest

import mmctrl
from mmctrl.controllers import CONTROLLERS
from mmctrl.errors import ParameterError, ScenarioError

#: modules whose signatures the kernel refactor of issue 13 is rewriting; each joins the
#: rule (leaves this set) once that refactor lands
KERNEL_REFACTOR: set[str] = set()


def _public_modules() -> Iterator[Any]:
    yield mmctrl
    for info in pkgutil.walk_packages(mmctrl.__path__, "mmctrl."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        yield importlib.import_module(info.name)


def _public_functions() -> dict[str, Callable[..., Any]]:
    found: dict[str, Callable[..., Any]] = {}
    for module in _public_modules():
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if inspect.isfunction(obj) and obj.__module__ not in KERNEL_REFACTOR:
                found.setdefault(f"{obj.__module__}.{obj.__qualname__}", obj)
    return found


def undocumented_parameters(function: Callable[..., Any]) -> list[str]:
    """The parameters of ``function`` whose names its docstring does not contain as words."""
    doc = inspect.getdoc(function) or ""
    return [
        name
        for name in inspect.signature(function).parameters
        if name not in ("self", "cls") and not re.search(rf"\b{re.escape(name)}\b", doc)
    ]


def test_the_rule_sees_a_missing_parameter() -> None:
    def documented(a: int, *, b: int = 0) -> int:
        """``a`` plus ``b``."""
        return a + b

    def half(a: int, b: int) -> int:
        """Twice ``a``."""
        return 2 * a

    assert undocumented_parameters(documented) == []
    assert undocumented_parameters(half) == ["b"]


def test_every_public_function_documents_its_parameters() -> None:
    functions = _public_functions()
    assert "mmctrl.studies.sweep.run.run_sweep" in functions and len(functions) > 50
    missing = {name: gaps for name, f in functions.items() if (gaps := undocumented_parameters(f))}
    assert not missing, "parameters missing from docstrings: " + "; ".join(
        f"{name}({', '.join(gaps)})" for name, gaps in sorted(missing.items())
    )


# ------------------------------------------------------------------ unknown keywords


def _refused(call: Callable[[], Any], error: type[Exception], *words: str) -> str:
    with pytest.raises(error) as info:
        call()
    text = str(info.value)
    for word in words:
        assert word in text, text
    return text


@pytest.mark.parametrize(
    "key",
    [
        "bogus",
        "robot.bogus",
        "reference.bogus",
        "reference.base.bogus",
        "initial.bogus",
        "uncertainty.0.bogus",
        "limits.bogus",
        "report.bogus",
    ],
)
def test_unknown_scenario_keys_are_refused(key: str) -> None:
    from mmctrl.studies.scenario import Scenario, apply_overrides, load_scenario

    scenario = load_scenario("case-b")
    _refused(lambda: apply_overrides(scenario, [f"{key}=1"]), ScenarioError, f"--set {key}=1")
    # and in a file: the same table with the key added
    parts = key.split(".")
    data: Any = copy.deepcopy(scenario.table)
    node = data
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
    node[parts[-1]] = 1
    _refused(lambda: Scenario.from_dict(data, source="bad.toml"), ScenarioError, "bad.toml")


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_unknown_controller_parameters_are_refused(name: str, base_only: Any) -> None:
    from mmctrl.controllers import make_controller
    from mmctrl.model.dynamics import ReducedDynamics
    from mmctrl.studies.scenario import Scenario, apply_overrides, load_scenario

    nominal = ReducedDynamics(base_only)
    _refused(lambda: make_controller(name, nominal, bogus=1), ParameterError, "bogus")
    _refused(
        lambda: make_controller(name, nominal, kinematic_gains={"bogus": 1}),
        ParameterError,
        "bogus",
    )
    scenario = load_scenario("case-b")
    if name in scenario.controller_names:  # a TOML table, through --set and in a file
        _refused(
            lambda: apply_overrides(scenario, [f"controllers.{name}.bogus=1"]),
            ScenarioError,
            "unknown parameter",
            "bogus",
        )
        data = copy.deepcopy(scenario.table)
        data["controllers"][name]["bogus"] = 1
        _refused(
            lambda: Scenario.from_dict(data, source="bad.toml"),
            ScenarioError,
            "bad.toml",
            f"controllers.{name}",
            "bogus",
        )


def test_unknown_study_and_sweep_keys_are_refused() -> None:
    from mmctrl.studies.parameter import parse_studies
    from mmctrl.studies.scenario import load_scenario
    from mmctrl.studies.sweep import plan_samples, run_sweep

    scenario = load_scenario("case-b")
    study = {"controller": "ctc", "parameter": "K4", "values": [1.0], "bogus": 1}
    bad = scenario.with_value("report.study", [study])
    _refused(lambda: parse_studies(bad), ScenarioError, "bogus")
    _refused(
        lambda: plan_samples(scenario, {"controllers.ctc.bogus": "uniform(0, 1)"}, 1),
        ScenarioError,
        "no parameter 'bogus'",
    )
    with pytest.raises(TypeError, match="bogus"):
        run_sweep(scenario, {}, 1, out="unused", bogus=1)  # type: ignore[call-arg]
