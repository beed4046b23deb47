"""The embedded driving task object: synthetic CARLA-format demonstrations and batched route-run evaluation."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from gabril_bench.errors import ConfigError, DataNotFoundError
from gabril_bench.task import CostHint, DataRequest, EpisodeResult, PolicyFn, TaskBase, TaskInfo


@dataclass(frozen=True)
class BudgetDemos:
    """How a budget's demonstrations are made: ``episodes`` per training route (per model when ``per_model``: shared
    by its training routes), a per-demonstration step cap, and how the expert drives them (``demo_noise``,
    ``expert_brake``; the task options of those names override them). The defaults are the expert's own driving."""

    episodes: int
    max_demo_steps: int | None = None
    per_model: bool = False
    demo_noise: str = "none"
    expert_brake: str = "pwm"


#: Per budget; a budget not listed gets ``quick``'s. Smoke demos are short (first 150 steps = 15 s of driving); the
#: paper budget matches the official 20 episodes per route. ``quick`` gives each model 20 (the mixed task 5 of each
#: of its 4 routes, so its cells cost what a single route's do), driven with execution noise (DART: they show how
#: to recover) and contiguous brake phases: with 5 demonstrations of the expert's own driving BC memorised them and
#: stayed at the blind-policy floor (measured: docs/driving.md, "Learning at a CPU budget").
DEMO_SETTINGS: dict[str, BudgetDemos] = {
    "smoke": BudgetDemos(1, 150),
    "quick": BudgetDemos(20, per_model=True, demo_noise="dart", expert_brake="hysteresis"),
    "paper": BudgetDemos(20),
}


def budget_demos(budget: str) -> BudgetDemos:
    """The demonstration settings of ``budget`` (:data:`DEMO_SETTINGS`)."""
    return DEMO_SETTINGS.get(budget, DEMO_SETTINGS["quick"])


#: Frame downscale factor per budget (1 = the official 180 x 320). At 180 x 320 the official encoder trains at
#: 7-45 samples/s on a 2-core CPU; 45 x 80 frames train about 20x faster (docs/driving.md, "Learning at a CPU
#: budget"). Budgets not listed, ``paper`` among them, keep the official frames. A task option
#: ``frame_downscale`` overrides it.
FRAME_DOWNSCALE: dict[str, int] = {"smoke": 4, "quick": 4, "starter": 4}
GENERATION_SEED = 0
ACTION_NAMES = ("throttle", "steer", "brake", "hand_brake", "reverse", "manual_gear_shift", "gear")
#: The ``split`` option of a task evaluated on both splits (the paper's protocol: one model, seen + unseen runs).
BOTH_SPLITS = "seen+unseen"


class EmbeddedDrivingTask(TaskBase):
    """One scenario (or the mixed set) in one split, or in both splits, of the embedded backend.

    Options: ``scenario`` (a scenario name or ``mixed``), ``split`` (``seen``, ``unseen`` or ``seen+unseen``),
    ``binary_brake`` (default True, the official decoder), ``held_gaze`` (``valid``, the official default, or
    ``invalid``; see :func:`gabril_bench.data.gabril_carla.read_gabril_carla`) and ``scoring`` (``official``,
    the default: min-speed penalty applied; ``bench2drive``: dropped) and ``confounded`` (default False: the
    confounded variant, whose frames show the ego's previous control, in demonstrations and in evaluation; see
    :func:`gabril_bench_tasks.driving.embedded.env.draw_control_indicator`) and ``frame_downscale`` (1, 2 or 4: frames
    averaged over blocks of that size in training and evaluation; default: the budget's, :data:`FRAME_DOWNSCALE`,
    once :meth:`for_budget` is called, else 1) and ``demo_noise`` (``none`` or ``dart``: the
    demonstrations are driven with execution noise, labels stay the expert's;
    :mod:`gabril_bench_tasks.driving.embedded.demo_noise`) and ``expert_brake`` (``pwm`` or ``hysteresis``:
    the demonstrating expert's brake encoding, :class:`gabril_bench_tasks.driving.embedded.expert.ExpertDriver`); both
    default to the budget's :data:`DEMO_SETTINGS` once :meth:`for_budget` is called (``dart`` and ``hysteresis``
    at ``quick``), else to ``none`` and ``pwm``.

    ``TaskInfo.confounded`` stays False for the confounded variant: that flag makes the trainer draw the Atari
    action digit, while here the environment itself draws the indicator (``info().extra["confounded"]``).
    """

    def __init__(self, spec):
        from gabril_bench_tasks.driving.embedded.scenarios import SCENARIO_NAMES
        from gabril_bench_tasks.driving_common.score import DEFAULT_SCORING, SCORINGS

        from gabril_bench.data.gabril_carla import DEFAULT_HELD_GAZE, HELD_GAZE

        self.spec = spec
        self.split: str = spec.options["split"]
        self.scenario: str = spec.options["scenario"]
        self.binary_brake: bool = bool(spec.options.get("binary_brake", True))
        self.held_gaze: str = spec.options.get("held_gaze", DEFAULT_HELD_GAZE)
        self.scoring: str = spec.options.get("scoring", DEFAULT_SCORING)
        self.confounded: bool = bool(spec.options.get("confounded", False))
        from gabril_bench_tasks.driving.embedded.demo_noise import NOISE_PRESETS
        from gabril_bench_tasks.driving.embedded.expert import BRAKE_ENCODINGS
        from gabril_bench_tasks.driving.embedded.resolution import check_factor

        self.expert_brake: str = spec.options.get("expert_brake", BudgetDemos.expert_brake)
        if self.expert_brake not in BRAKE_ENCODINGS:
            raise ConfigError(f"task {spec.name}: expert_brake must be one of {', '.join(BRAKE_ENCODINGS)}, "
                              f"got {self.expert_brake!r}")
        self.demo_noise: str = spec.options.get("demo_noise", BudgetDemos.demo_noise)
        if self.demo_noise not in NOISE_PRESETS:
            raise ConfigError(f"task {spec.name}: demo_noise must be one of {', '.join(NOISE_PRESETS)}, "
                              f"got {self.demo_noise!r}")

        self.downscale: int = check_factor(spec.options.get("frame_downscale", 1), f"task {spec.name}")
        if self.split not in ("seen", "unseen", BOTH_SPLITS):
            raise ConfigError(f"task {spec.name}: split must be 'seen', 'unseen' or {BOTH_SPLITS!r}, "
                              f"got {self.split!r}")
        if self.scenario != "mixed" and self.scenario not in SCENARIO_NAMES:
            raise ConfigError(f"task {spec.name}: unknown scenario {self.scenario!r}; use one of "
                              f"{', '.join(SCENARIO_NAMES)} or 'mixed'")
        if self.held_gaze not in HELD_GAZE:
            raise ConfigError(f"task {spec.name}: held_gaze must be one of {', '.join(HELD_GAZE)}")
        if self.scoring not in SCORINGS:
            raise ConfigError(f"task {spec.name}: scoring must be one of {', '.join(SCORINGS)}")

    def for_budget(self, budget: str) -> EmbeddedDrivingTask:
        """A copy of this task at ``budget``'s frame resolution (:data:`FRAME_DOWNSCALE`) and demonstration
        recipe (:data:`DEMO_SETTINGS`), except what its options fix. The original is left as it was, so a task
        object shared between budgets keeps its own settings."""
        task = copy.copy(self)
        if "frame_downscale" not in self.spec.options:
            task.downscale = FRAME_DOWNSCALE.get(budget, 1)
        demos = budget_demos(budget)
        for option in ("demo_noise", "expert_brake"):
            if option not in self.spec.options:
                setattr(task, option, getattr(demos, option))
        return task

    @property
    def eval_splits(self) -> tuple[str, ...]:
        return ("seen", "unseen") if self.split == BOTH_SPLITS else (self.split,)

    @classmethod
    def eval_rows(cls, spec, episodes: int) -> int:
        """Route runs of a grid cell whose budget asks for ``episodes``: that many per evaluated split."""
        return int(episodes) * (2 if spec.options.get("split") == BOTH_SPLITS else 1)

    def _split_counts(self, episodes: int) -> list[tuple[str, int]]:
        """``episodes`` runs in all: a seen+unseen task gives ceil(N/2) to seen and N // 2 to unseen."""
        if len(self.eval_splits) == 1:
            return [(self.split, int(episodes))]
        return [("seen", (int(episodes) + 1) // 2), ("unseen", int(episodes) // 2)]

    # ----------------------------------------------------------------- scenarios
    def split_scenarios(self, split: str):
        """The scenarios this task evaluates on in ``split``."""
        from gabril_bench_tasks.driving.embedded.scenarios import get_scenario, scenarios

        return list(scenarios(split)) if self.scenario == "mixed" else [get_scenario(self.scenario, split)]

    def eval_scenarios(self):
        return [s for split in self.eval_splits for s in self.split_scenarios(split)]

    def train_scenarios(self):
        """The seen routes whose demonstrations train the model (the paired seen route for unseen tasks)."""
        from gabril_bench_tasks.driving.embedded.scenarios import training_scenario

        seen = []
        for s in self.eval_scenarios():
            t = training_scenario(s)
            if t not in seen:
                seen.append(t)
        return seen

    # ----------------------------------------------------------------- protocol
    def info(self) -> TaskInfo:
        from gabril_bench_tasks.driving.embedded import EVAL_START_SEED, FRAME_STACK, POLICY_HZ
        from gabril_bench_tasks.driving.embedded.resolution import downscaled_size

        h, w = downscaled_size(self.downscale)
        return TaskInfo(
            domain="driving", obs_shape=(FRAME_STACK, h, w), discrete=False, num_actions=7,
            name=self.spec.name, drop_first=False, confounded=False, val_ratio=0.9999,
            extra={"backend": "embedded", "split": self.split, "scenario": self.scenario,
                   "eval_routes": [s.route_id for s in self.eval_scenarios()],
                   "train_routes": [s.route_id for s in self.train_scenarios()],
                   "action_names": list(ACTION_NAMES), "policy_hz": POLICY_HZ,
                   "eval_splits": list(self.eval_splits), "eval_start_seed": EVAL_START_SEED,
                   "binary_brake": self.binary_brake, "held_gaze": self.held_gaze, "scoring": self.scoring,
                   "confounded": self.confounded, "frame_downscale": self.downscale,
                   "demo_noise": self.demo_noise, "expert_brake": self.expert_brake,
                   "confounder": "previous-control indicator" if self.confounded else None},
        )

    def availability(self) -> tuple[bool, str]:
        try:
            import highway_env  # noqa: F401
            import pygame  # noqa: F401
        except Exception as exc:  # ImportError, or pygame failing to initialise
            return False, (f"the embedded driving backend needs highway-env and pygame ({exc}); install them with "
                           "`pip install 'gabril-bench[driving]'` (or `pip install highway-env`)")
        return True, ""

    def _settings(self, request: DataRequest) -> tuple[int, int | None]:
        demos = budget_demos(request.budget)
        episodes, cap = demos.episodes, demos.max_demo_steps
        if demos.per_model:
            episodes = max(1, episodes // len(self.train_scenarios()))
        if request.num_episodes is not None:
            if int(request.num_episodes) < 1:
                raise ConfigError(f"num_episodes must be >= 1 (episodes per route), got {request.num_episodes}")
            episodes = int(request.num_episodes)
        return episodes, cap

    def data_identity(self, request: DataRequest) -> dict[str, Any]:
        from gabril_bench_tasks.driving.embedded import GENERATOR_VERSION
        from gabril_bench_tasks.driving.embedded.generate import cache_dir, cache_key

        episodes, cap = self._settings(request)
        root = cache_dir("seen", seed=GENERATION_SEED, max_demo_steps=cap, out_dir=request.data_root,
                         confounded=self.confounded, demo_noise=self.demo_noise,
                         expert_brake=self.expert_brake)
        return {"source": "synthetic", "format": "gabril-carla", "generator": "gabril_bench.driving.embedded",
                "generator_version": GENERATOR_VERSION, "cache": root.name,
                "key": cache_key("seen", GENERATION_SEED, cap, self.confounded, self.demo_noise, self.expert_brake),
                "confounded": self.confounded,
                "train_routes": [s.route_id for s in self.train_scenarios()], "episodes_per_route": episodes,
                "max_demo_steps": cap, "gaze_fraction": request.gaze_fraction, "held_gaze": self.held_gaze,
                # the evaluation rule, so that cells scored by another rule get other keys
                "scoring": self.scoring,
                # only when not the official frames: cells made before frame sizes varied keep their keys
                **({"frame_downscale": self.downscale} if self.downscale != 1 else {})}

    def artefact_scope(self) -> tuple[str, str]:
        """Artefacts are named per scenario (the split and the rest are in the data identity)."""
        return self.scenario, ""

    def cost_hint(self, request: DataRequest) -> CostHint:
        """A demonstration is at most its route's step limit long where the budget gives no step cap."""
        return CostHint(demo_steps=max(s.max_steps for s in self.train_scenarios()))

    def load_demos(self, request: DataRequest, progress: bool = True):
        """Demonstrations of the training routes (generated on first use, then cached), route-major."""
        from gabril_bench_tasks.driving.embedded.generate import load_synthetic_driving, synthesize_driving

        ok, why = self.availability()
        if not ok:
            raise DataNotFoundError(f"{self.spec.name}: cannot generate its synthetic demonstrations: {why}")
        episodes, cap = self._settings(request)
        route_ids = [s.route_id for s in self.train_scenarios()]
        root = synthesize_driving("seen", episodes_per_route=episodes, seed=GENERATION_SEED,
                                  out_dir=request.data_root, progress=progress, routes=route_ids,
                                  max_demo_steps=cap, confounded=self.confounded, demo_noise=self.demo_noise,
                                  expert_brake=self.expert_brake)
        demo = load_synthetic_driving(root, route_ids, episodes, held_gaze=self.held_gaze)
        if self.downscale != 1:
            from gabril_bench_tasks.driving.embedded.resolution import downscale

            demo.frames = downscale(demo.frames, self.downscale)
            demo.meta["frame_downscale"] = self.downscale
        demo.meta.update(task=self.spec.name, train_split="seen", eval_split=self.split, budget=request.budget)
        return demo

    def evaluate(self, policy: PolicyFn, *, episodes: int, seed: int, max_steps: int | None = None,
                 progress: bool = True) -> list[EpisodeResult]:
        """``episodes`` route runs; in a split, run e drives route ``e % R`` with environment seed
        ``400 + seed + e // R``. A ``seen+unseen`` task runs ``ceil(episodes/2)`` seen runs, then
        ``episodes // 2`` unseen runs (``extra["split"]`` says which); its grid cells ask for twice the
        budget's count (:meth:`eval_rows`), so each split gets the budget's episodes.

        One batched policy call per step over up to 8 simultaneous runs; a CPU policy on T >= 2 torch threads has
        its runs split over T forked processes, one thread each (the same results run by run; see
        :func:`gabril_bench_tasks.driving.embedded.evaluate.run_policy`). ``max_steps`` caps each run (default: the
        route's own timeout, 40-65 s of simulated time at 10 Hz).
        """
        from gabril_bench_tasks.driving.embedded.evaluate import (
            route_runs_for,
            run_policy,
            to_episode_results,
        )

        if self.downscale != 1:
            from gabril_bench_tasks.driving.embedded.resolution import DownscaledPolicy

            policy = DownscaledPolicy(policy, self.downscale)
        runs = [run for split, n in self._split_counts(episodes)
                for run in route_runs_for(self.split_scenarios(split), n, seed)]
        results = run_policy(policy, runs, max_steps=max_steps, binary_brake=self.binary_brake, progress=progress,
                             confounded=self.confounded)
        return to_episode_results(results, scoring=self.scoring)
