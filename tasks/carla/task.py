"""The CARLA tasks: GABRIL CARLA data in, Leaderboard route runs out.

Options shared by both task classes (all in the task spec's ``options``):

* ``held_gaze``: ``valid`` (default, official: every recorded gaze sample is used) or ``invalid`` (held
  samples marked missing); see :func:`gabril_bench.data.gabril_carla.read_gabril_carla`;
* ``step_counting``: ``official_double`` (default, the official agent's two steps per tick) or ``single``;
  see :mod:`gabril_bench_tasks.carla.agent`;
* ``scoring``: ``official`` (default: the official statistics manager, min-speed penalty applied) or
  ``bench2drive`` (dropped); see :mod:`gabril_bench_tasks.driving_common.score`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gabril_bench.errors import ConfigError, DataNotFoundError, UnavailableError
from gabril_bench.task import CostHint, DataRequest, EpisodeResult, PolicyFn, TaskBase, TaskInfo

DATASET_DIR = "bench2drive220"  # <data_root>/bench2drive220/route_<id>/seed_<s>/ (official layout)


class CarlaRouteTask(TaskBase):
    """Trains on the 200 demonstrations of the 10 seen routes; evaluates on the task's own route."""

    def __init__(self, spec):
        from gabril_bench_tasks.carla.agent import DEFAULT_STEP_COUNTING, STEP_COUNTINGS
        from gabril_bench_tasks.driving_common.score import DEFAULT_SCORING, SCORINGS

        from gabril_bench.data.gabril_carla import DEFAULT_HELD_GAZE, HELD_GAZE

        self.spec = spec
        self.route: str | None = spec.options.get("route")
        self.split: str = spec.options["split"]
        self.held_gaze: str = spec.options.get("held_gaze", DEFAULT_HELD_GAZE)
        self.step_counting: str = spec.options.get("step_counting", DEFAULT_STEP_COUNTING)
        self.scoring: str = spec.options.get("scoring", DEFAULT_SCORING)
        for name, value, choices in (("held_gaze", self.held_gaze, HELD_GAZE),
                                     ("step_counting", self.step_counting, STEP_COUNTINGS),
                                     ("scoring", self.scoring, SCORINGS)):
            if value not in choices:
                raise ConfigError(f"task {spec.name}: {name} must be one of {', '.join(choices)}, got {value!r}")

    def info(self) -> TaskInfo:
        return TaskInfo(domain="driving", obs_shape=(2, 180, 320), discrete=False, num_actions=7,
                        name=self.spec.name, drop_first=False, confounded=False, val_ratio=0.9999,
                        extra={"backend": "carla", "held_gaze": self.held_gaze,
                               "step_counting": self.step_counting, "scoring": self.scoring})

    def availability(self) -> tuple[bool, str]:
        from gabril_bench_tasks.carla.config import check_carla_server

        return check_carla_server()

    def artefact_scope(self) -> tuple[str, str]:
        """Artefacts are named per scenario (the routes and the rest are in the data identity)."""
        return str(self.spec.options.get("scenario", self.spec.name)), ""

    def cost_hint(self, request: DataRequest) -> CostHint:
        """Not estimable: the runs' cost is the CARLA server's, unknown before they run."""
        return CostHint(estimable=False)

    def _root(self, request: DataRequest) -> Path:
        from gabril_bench.data.roots import data_root

        return data_root(request.data_root) / DATASET_DIR

    def data_identity(self, request: DataRequest) -> dict[str, Any]:
        root = self._root(request)
        episodes = sorted(str(p.relative_to(root)) for p in root.glob("route_*/seed_*")) if root.is_dir() else []
        return {"source": "human", "dataset": DATASET_DIR, "episodes": len(episodes),
                "num_episodes": request.num_episodes, "held_gaze": self.held_gaze,
                # the evaluation rules, so that cells evaluated under other rules get other keys
                "step_counting": self.step_counting, "scoring": self.scoring}

    def load_demos(self, request: DataRequest, progress: bool = True):
        from gabril_bench_tasks.driving_common.routes import SEEN_ROUTES, TRAIN_SEEDS

        from gabril_bench.data.gabril_carla import read_gabril_carla

        root = self._root(request)
        if not root.is_dir():
            raise DataNotFoundError(
                f"no GABRIL CARLA data: looked for {root}/route_<id>/seed_<s>/ (the official bench2drive220 "
                f"layout). Put the dataset there, or pass --data-root / set GABRIL_BENCH_DATA.")
        seeds = list(TRAIN_SEEDS)
        if request.num_episodes is not None:
            seeds = seeds[: request.num_episodes]
        return read_gabril_carla(root, routes=[r.route_id for r in SEEN_ROUTES], seeds=seeds,
                                 held_gaze=self.held_gaze)

    def route_runs(self, episodes: int, seed: int) -> list[tuple[str, str, int]]:
        """``(split, route_id, run seed)`` of each evaluation run: seeds 400 + seed + e on this task's route."""
        from gabril_bench_tasks.driving_common.routes import TEST_START_SEED

        assert self.route is not None
        return [(self.split, self.route, TEST_START_SEED + int(seed) + e) for e in range(int(episodes))]

    def evaluate(self, policy: PolicyFn, *, episodes: int, seed: int, max_steps: int | None = None,
                 progress: bool = True) -> list[EpisodeResult]:
        """One Leaderboard run per entry of :meth:`route_runs`, through the launcher."""
        from gabril_bench_tasks.carla.config import load_carla_config
        from gabril_bench_tasks.carla.launcher import launch_route

        checkpoint = getattr(policy, "checkpoint_path", None)
        if checkpoint is None:
            raise UnavailableError("CARLA evaluation runs the policy inside the Leaderboard process and needs the "
                                   "cell's checkpoint path; run it through `gabril-bench run`")
        config = load_carla_config()
        out_dir = Path(checkpoint).parent / "carla"
        runs = self.route_runs(episodes, seed)
        several_splits = len({split for split, _, _ in runs}) > 1
        results = []
        for e, (split, route_id, run_seed) in enumerate(runs):
            folder = out_dir / (f"{split}_run_{e}" if several_splits else f"run_{e}")
            run = launch_route(config, route_id, run_seed, checkpoint, folder,
                               agent_options={"step_counting": self.step_counting}, scoring=self.scoring)
            result = run.to_episode_result(e)
            result.extra["split"] = split
            results.append(result)
        return results


class CarlaProtocolTask(CarlaRouteTask):
    """The paper's protocol: the same training, evaluated on route runs of the seen and the unseen routes.

    A grid cell asks for ``min(budget episodes, runs_per_split)`` runs per split (option ``runs_per_split``,
    default 40, the paper's), :meth:`eval_rows` in all. ``evaluate(episodes=N)`` runs ``ceil(N/2)`` seen runs,
    then ``N // 2`` unseen runs: in a split, run e drives route ``e % 10`` with seed ``400 + seed + e // 10``.
    """

    def __init__(self, spec):
        super().__init__(spec)
        self.runs_per_split = self.runs_per_split_of(spec)
        if self.runs_per_split < 1:
            raise ConfigError(f"task {spec.name}: runs_per_split must be >= 1, got {self.runs_per_split}")

    @staticmethod
    def runs_per_split_of(spec) -> int:
        return int(spec.options.get("runs_per_split", 40))

    @classmethod
    def eval_rows(cls, spec, episodes: int) -> int:
        """Route runs of a cell whose budget asks for ``episodes``: that many per split, capped per split."""
        return 2 * min(int(episodes), cls.runs_per_split_of(spec))

    def route_runs(self, episodes: int, seed: int) -> list[tuple[str, str, int]]:
        from gabril_bench_tasks.driving_common.routes import TEST_START_SEED, route_ids

        out = []
        for split, n in (("seen", (int(episodes) + 1) // 2), ("unseen", int(episodes) // 2)):
            ids = route_ids(split)
            out += [(split, ids[e % len(ids)], TEST_START_SEED + int(seed) + e // len(ids)) for e in range(n)]
        return out
