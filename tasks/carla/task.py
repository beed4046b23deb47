"""The CARLA route task: GABRIL CARLA data in, Leaderboard route runs out."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gabril_bench.errors import DataNotFoundError, UnavailableError
from gabril_bench.task import DataRequest, EpisodeResult, PolicyFn, TaskInfo

DATASET_DIR = "bench2drive220"  # <data_root>/bench2drive220/route_<id>/seed_<s>/ (official layout)


class CarlaRouteTask:
    def __init__(self, spec):
        self.spec = spec
        self.route: str = spec.options["route"]
        self.split: str = spec.options["split"]

    def info(self) -> TaskInfo:
        return TaskInfo(domain="driving", obs_shape=(2, 180, 320), discrete=False, num_actions=7,
                        name=self.spec.name, drop_first=False, confounded=False, val_ratio=0.9999)

    def availability(self) -> tuple[bool, str]:
        from gabril_bench.driving.carla_config import check_carla_server

        return check_carla_server()

    def _root(self, request: DataRequest) -> Path:
        from gabril_bench.data.roots import data_root

        return data_root(request.data_root) / DATASET_DIR

    def data_identity(self, request: DataRequest) -> dict[str, Any]:
        root = self._root(request)
        episodes = sorted(str(p.relative_to(root)) for p in root.glob("route_*/seed_*")) if root.is_dir() else []
        return {"source": "human", "dataset": DATASET_DIR, "episodes": len(episodes),
                "num_episodes": request.num_episodes}

    def load_demos(self, request: DataRequest, progress: bool = True):
        from gabril_bench.data.gabril_carla import read_gabril_carla
        from gabril_bench.driving.routes import SEEN_ROUTES, TRAIN_SEEDS

        root = self._root(request)
        if not root.is_dir():
            raise DataNotFoundError(
                f"no GABRIL CARLA data: looked for {root}/route_<id>/seed_<s>/ (the official bench2drive220 "
                f"layout). Put the dataset there, or pass --data-root / set GABRIL_BENCH_DATA.")
        seeds = list(TRAIN_SEEDS)
        if request.num_episodes is not None:
            seeds = seeds[: request.num_episodes]
        return read_gabril_carla(root, routes=[r.route_id for r in SEEN_ROUTES], seeds=seeds)

    def evaluate(self, policy: PolicyFn, *, episodes: int, seed: int, max_steps: int | None = None,
                 progress: bool = True) -> list[EpisodeResult]:
        """One Leaderboard run per episode, seeds 400 + seed + e, on this task's route."""
        from gabril_bench.driving.carla_config import load_carla_config
        from gabril_bench.driving.carla_launcher import launch_route
        from gabril_bench.driving.routes import TEST_START_SEED

        checkpoint = getattr(policy, "checkpoint_path", None)
        if checkpoint is None:
            raise UnavailableError("CARLA evaluation runs the policy inside the Leaderboard process and needs the "
                                   "cell's checkpoint path; run it through `gabril-bench run`")
        config = load_carla_config()
        out_dir = Path(checkpoint).parent / "carla"
        results = []
        for e in range(episodes):
            run_seed = TEST_START_SEED + seed + e
            run = launch_route(config, self.route, run_seed, checkpoint, out_dir / f"run_{e}")
            results.append(run.to_episode_result(e))
        return results
