"""Plugin registry: methods, tasks and suites discovered through Python entry points.

Entry-point groups (a third-party package adds its own entries to the same groups):

* ``gabril_bench.methods`` -> a :class:`MethodSpec` (or an iterable of them)
* ``gabril_bench.tasks``   -> a :class:`TaskSpec` (or an iterable of them)
* ``gabril_bench.suites``  -> a :class:`SuiteSpec` (or an iterable of them)

Entry points are read lazily, on the first lookup, never at ``import gabril_bench``. Spec modules
must be light (no torch/gymnasium imports): the heavy object is built by the spec's ``factory``,
a ``"module:attribute"`` string imported only when the plugin is used.

Set ``GABRIL_BENCH_DISABLE_PLUGINS=1`` to load only the plugins shipped with gabril-bench itself.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

from .errors import RegistryError

GROUPS = {"methods": "gabril_bench.methods", "tasks": "gabril_bench.tasks", "suites": "gabril_bench.suites"}
DISABLE_ENV = "GABRIL_BENCH_DISABLE_PLUGINS"
BUILTIN_DISTRIBUTION = "gabril-bench"
#: An unknown-name error lists every registered name up to this many (methods, suites); beyond, the closest.
MAX_LISTED_NAMES = 40


def load_object(path: str) -> Any:
    """Import ``"package.module:attr.sub"`` and return the attribute."""
    if ":" not in path:
        raise RegistryError(f"factory {path!r} must look like 'package.module:attribute'")
    module_name, _, attr = path.partition(":")
    obj: Any = importlib.import_module(module_name)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


@dataclass(frozen=True)
class MethodRequirements:
    """What a method needs beyond observations and actions."""

    train_gaze: bool = False  # human gaze (masks or coordinates) at training time
    gaze_predictor: bool = False  # a pretrained gaze predictor (at training time, or test time, or both)
    test_gaze_predictor: bool = False  # runs the gaze predictor inside its policy at evaluation
    test_gaze: bool = False  # reads *human* gaze at evaluation (no built-in method does)
    vqvae: bool = False  # a pretrained VQ-VAE (OREO)
    domains: tuple[str, ...] = ("atari", "driving")

    def describe(self) -> str:
        parts = []
        if self.train_gaze:
            parts.append("gaze@train")
        if self.gaze_predictor:
            parts.append("gaze-predictor" + ("@test" if self.test_gaze_predictor else "@train"))
        if self.test_gaze:
            parts.append("gaze@test")
        if self.vqvae:
            parts.append("vq-vae")
        return ",".join(parts) or "-"


@dataclass(frozen=True)
class MethodSpec:
    """Light description of a method plugin.

    ``params`` is the method's frozen parameter dataclass (importable without torch); ``factory`` is
    ``"module:Class"`` of the :class:`gabril_bench.method.Method` subclass, imported on use.
    ``family`` orders the report like the paper: bc, architecture, regularization, dropout, other.
    """

    name: str
    version: str
    summary: str
    factory: str
    params: type
    requirements: MethodRequirements = field(default_factory=MethodRequirements)
    family: str = "other"
    order: int = 1000
    display_name: str = ""
    distribution: str = ""

    @property
    def label(self) -> str:
        return self.display_name or self.name

    def requirements_for(self, params: Any) -> MethodRequirements:
        """What the method needs under resolved ``params``, without importing its model (no torch).

        The params class may refine the declared :attr:`requirements` with a ``requirements(declared)``
        method (:meth:`gabril_bench.params.MethodParams.requirements`; GABRIL's ``target=teacher`` swaps
        human gaze for the gaze predictor). :meth:`gabril_bench.method.Method.requirements_for` returns the
        same, so ``list``, ``show``, plans and training agree."""
        hook = getattr(params, "requirements", None)
        return hook(self.requirements) if callable(hook) else self.requirements

    def load(self) -> type:
        return load_object(self.factory)


@dataclass(frozen=True)
class TaskSpec:
    """Light description of a task (one environment + data + evaluation protocol).

    ``factory`` is ``"module:Class"``, a task class (see :class:`gabril_bench.task.Task`; subclass
    :class:`gabril_bench.task.TaskBase` for the optional hooks' defaults): calling it with ``(spec)``
    returns a task object, and its ``eval_rows`` is asked before any is built. ``options`` holds the task's
    identity parameters (for example ``{"game": "Breakout", "variant": "confounded"}``).
    ``requires`` names external needs such as ``"carla-server"``. ``setting`` (``key=value``) marks a task that
    is another task with one thing changed that only some methods see (``gaze=shift:+8``: the same frames and
    actions, other gaze): reports put its results in the plain task's row, as a column of their own
    (``gabril@gaze=shift:+8``), so they share that row's BC baseline instead of merging with it.
    """

    name: str
    version: str
    summary: str
    factory: str
    domain: str
    options: dict = field(default_factory=dict)
    requires: tuple[str, ...] = ()
    tags: tuple[str, ...] = ()
    distribution: str = ""
    setting: str = ""

    def load(self, budget: Any = None):
        """The task object; with ``budget`` (a :class:`~gabril_bench.training.budgets.Budget` or its name),
        configured for it by its ``for_budget(name)`` hook (see :class:`gabril_bench.task.Task`)."""
        from .task import missing_hooks

        task = load_object(self.factory)(self)
        missing = missing_hooks(task)
        if missing:
            raise RegistryError(
                f"task {self.name}: {self.factory} built a {type(task).__name__} without "
                f"{', '.join(missing)}; subclass gabril_bench.task.TaskBase (it has the optional hooks' "
                "defaults) or define them")
        if budget is not None:
            task = task.for_budget(str(getattr(budget, "name", budget)))
        return task

    def __hash__(self) -> int:  # options is a dict; identity is the name
        return hash(self.name)


@dataclass(frozen=True)
class SuiteSpec:
    """A named list of tasks with suggested defaults for methods, seeds and budget."""

    name: str
    version: str
    summary: str
    tasks: tuple[str, ...]
    methods: tuple[str, ...] = ()
    seeds: tuple[int, ...] = ()
    budget: str = ""
    distribution: str = ""
    #: ``"<task glob>:<method>"`` pairs: when set (and ``--methods`` is not given) the suite runs only these
    #: (task, method) combinations of its tasks x methods, e.g. ``("*-normal-v0:bc", "*-confounded-v0:gabril")``.
    pairs: tuple[str, ...] = ()


_SPEC_TYPES = {"methods": MethodSpec, "tasks": TaskSpec, "suites": SuiteSpec}


class Registry:
    """Name -> spec tables for one entry-point group, filled on first use."""

    def __init__(self, kind: str):
        if kind not in GROUPS:
            raise ValueError(kind)
        self.kind = kind
        self._specs: dict[str, Any] | None = None

    def _entry_points(self) -> list[metadata.EntryPoint]:
        return list(metadata.entry_points(group=GROUPS[self.kind]))

    def _load(self) -> dict[str, Any]:
        specs: dict[str, Any] = {}
        only_builtin = os.environ.get(DISABLE_ENV, "").strip() not in ("", "0", "false", "False")
        seen_eps: set[tuple[str, str]] = set()
        for ep in self._entry_points():
            dist = ep.dist.name if ep.dist is not None else "<unknown>"
            if (dist, ep.value) in seen_eps:  # the same distribution visible twice on sys.path
                continue
            seen_eps.add((dist, ep.value))
            if only_builtin and dist.replace("_", "-") != BUILTIN_DISTRIBUTION:
                continue
            try:
                loaded = ep.load()
            except Exception as exc:  # a broken third-party plugin must say who it is
                raise RegistryError(
                    f"{self.kind} entry point {ep.name!r} = {ep.value!r} from distribution {dist!r} failed to "
                    f"load: {exc}. Fix or uninstall that package, or set {DISABLE_ENV}=1."
                ) from exc
            for spec in self._as_specs(loaded, ep, dist):
                self._add(specs, spec)
        return specs

    def _as_specs(self, loaded: Any, ep: metadata.EntryPoint, dist: str) -> Iterable[Any]:
        spec_type = _SPEC_TYPES[self.kind]
        items = [loaded] if isinstance(loaded, spec_type) else list(loaded)
        for item in items:
            if not isinstance(item, spec_type):
                raise RegistryError(
                    f"{self.kind} entry point {ep.name!r} from {dist!r} gave {type(item).__name__}, "
                    f"expected {spec_type.__name__}"
                )
            yield _with_distribution(item, dist)

    def _add(self, specs: dict[str, Any], spec: Any) -> None:
        key = spec.name.lower()
        if key in specs:
            other = specs[key]
            raise RegistryError(
                f"{self.kind[:-1]} name {spec.name!r} is registered twice: by distribution "
                f"{other.distribution!r} and by {spec.distribution!r}. Uninstall one of them, or rename the plugin; "
                f"set {DISABLE_ENV}=1 to load only the built-in plugins meanwhile."
            )
        specs[key] = spec

    def register(self, spec: Any) -> None:
        """Add a spec at runtime (tests, notebooks); same duplicate rule as entry points."""
        self._add(self.all_by_key(), spec)

    def all_by_key(self) -> dict[str, Any]:
        if self._specs is None:
            self._specs = self._load()
        return self._specs

    def names(self) -> list[str]:
        return [s.name for s in self.all()]

    def all(self) -> list[Any]:
        specs = list(self.all_by_key().values())
        if self.kind == "methods":
            specs.sort(key=lambda s: (s.order, s.name))
        else:
            specs.sort(key=lambda s: s.name)
        return specs

    def get(self, name: str) -> Any:
        try:
            return self.all_by_key()[name.lower()]
        except KeyError:
            raise RegistryError(
                f"unknown {self.kind[:-1]} {name!r}. {self._known_hint(name)}. See `gabril-bench list {self.kind}`."
            ) from None

    def _known_hint(self, name: str) -> str:
        """The registered names when they are few; else their count and the closest ones (hundreds of tasks)."""
        import difflib

        names = self.names()
        if len(names) <= MAX_LISTED_NAMES:
            return f"Registered {self.kind}: {', '.join(names) or '(none)'}"
        close = difflib.get_close_matches(name, names, n=5, cutoff=0.6)
        return f"{len(names)} {self.kind} are registered" + (f"; the closest: {', '.join(close)}" if close else "")

    def __contains__(self, name: str) -> bool:
        return name.lower() in self.all_by_key()

    def reset(self) -> None:
        self._specs = None


def _with_distribution(spec: Any, dist: str) -> Any:
    if spec.distribution:
        return spec
    import dataclasses

    return dataclasses.replace(spec, distribution=dist)


methods = Registry("methods")
tasks = Registry("tasks")
suites = Registry("suites")


def reset_all() -> None:
    """Forget loaded entry points (for tests that install plugins)."""
    for reg in (methods, tasks, suites):
        reg.reset()
