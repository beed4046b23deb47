"""Helpers shared by the runner tests (imported by name; tests/runner is on sys.path)."""

from __future__ import annotations

SMOKE = ["--budget", "smoke", "--eval-episodes", "2", "--eval-max-steps", "30", "--quiet"]


def grid_args(store, data_root, tasks: str, methods: str, seeds: str, *extra: str) -> list[str]:
    return ["run", "--tasks", tasks, "--methods", methods, "--seeds", seeds, "--store", str(store),
            "--data-root", str(data_root), *SMOKE, *extra]


def episode_table(store):
    """Per-episode results keyed by cell and episode, for comparing executors."""
    from gabril_bench.runner.store import ResultStore

    df = ResultStore(store).collect()
    return df.sort_values(["cell", "episode"]).reset_index(drop=True)[
        ["cell", "task", "method", "params_hash", "train_seed", "episode", "eval_seed", "score", "length"]]


REF_TASK = "Breakout-confounded-v0"
REF_METHODS = "gabril[target=teacher]"  # 2 seeds need the same gaze-predictor artefact at the same time
