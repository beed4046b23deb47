"""The Task protocol's declared hooks: TaskBase's defaults, the tasks' own, and what the framework asks of them."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from gabril_bench import registry
from gabril_bench.errors import RegistryError
from gabril_bench.registry import TaskSpec
from gabril_bench.requirements import CHECKERS, check_requirements
from gabril_bench.runner.grid import task_eval_rows
from gabril_bench.task import TASK_HOOKS, CostHint, DataRequest, Task, TaskBase, missing_hooks


class _Bare:
    """A task object from before the hooks were declared: no for_budget, eval_rows, cost_hint or artefact_scope."""

    def __init__(self, spec):
        self.spec = spec

    def info(self): ...
    def availability(self): return True, ""
    def data_identity(self, request): return {}
    def load_demos(self, request, progress=True): ...
    def evaluate(self, policy, *, episodes, seed, max_steps=None, progress=True): return []


class _Based(TaskBase, _Bare):
    pass


def _spec(factory: str) -> TaskSpec:
    return TaskSpec(name="hooks-test-v0", version="v0", summary="", factory=factory, domain="atari")


def test_task_base_defaults():
    task = _Based(_spec(f"{__name__}:_Based"))
    assert isinstance(task, Task) and missing_hooks(task) == []
    assert task.for_budget("quick") is task
    assert _Based.eval_rows(task.spec, 7) == 7
    assert task.cost_hint(DataRequest()) is None
    task.info = lambda: SimpleNamespace(name="hooks-test-v0")
    assert task.artefact_scope() == ("hooks-test-v0", "")
    assert task_eval_rows(task.spec, 7) == 7


def test_a_task_without_the_hooks_is_refused_in_one_line():
    spec = _spec(f"{__name__}:_Bare")
    assert missing_hooks(_Bare(spec)) == ["for_budget", "eval_rows", "cost_hint", "artefact_scope"]
    with pytest.raises(RegistryError, match=r"without for_budget, eval_rows, cost_hint, artefact_scope; subclass "
                                            r"gabril_bench.task.TaskBase") as err:
        spec.load("quick")
    assert "\n" not in str(err.value)


def test_built_in_tasks_declare_every_hook():
    for name in ("Breakout-normal-v0", "driving-mixed-v0", "driving-seen-highway-v0", "carla-mixed-v0",
                 "carla-seen-route2416-v0"):
        spec = registry.tasks.get(name)
        task = spec.load("smoke")
        assert isinstance(task, TaskBase) and missing_hooks(task) == [], name
        assert all(callable(getattr(task, hook)) for hook in TASK_HOOKS)


def test_driving_cost_hints():
    embedded = registry.tasks.get("driving-mixed-v0").load("quick")
    from gabril_bench_tasks.driving.embedded.scenarios import BY_ROUTE_ID

    routes = [s.route_id for s in embedded.train_scenarios()]
    assert embedded.cost_hint(DataRequest(budget="quick")) == CostHint(
        demo_steps=max(BY_ROUTE_ID[r].max_steps for r in routes))
    carla = registry.tasks.get("carla-mixed-v0").load("quick")
    assert carla.cost_hint(DataRequest(budget="quick")) == CostHint(estimable=False)
    atari = registry.tasks.get("Breakout-normal-v0").load("quick")
    assert atari.cost_hint(DataRequest(budget="quick")) is None


def test_the_carla_package_registers_its_requirement():
    registry.tasks.get("carla-mixed-v0")  # the registry has read the CARLA task specs
    assert CHECKERS["carla-server"].__module__ == "gabril_bench_tasks.carla"
    ok, reason = check_requirements(["no-such-thing"])
    assert not ok and "register_checker" in reason


def test_built_in_tasks_name_their_artefacts_as_before():
    """The artefact names (and identities) that stores already hold: game and variant for Atari, the scenario
    for the driving families."""
    expected = {"Breakout-confounded-v0": ("Breakout", "confounded"), "driving-seen-highway-v0": ("highway", ""),
                "driving-mixed-v0": ("mixed", ""), "carla-mixed-v0": ("mixed", "")}
    for name, scope in expected.items():
        assert registry.tasks.get(name).load("smoke").artefact_scope() == scope, name
