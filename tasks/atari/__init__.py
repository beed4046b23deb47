"""Atari tasks: the paper's 15 games x {normal, confounded}, plus the atari-normal/atari-confounded suites.

Light module: specs only. The task objects live in :mod:`gabril_bench_tasks.atari.task`.
"""

from gabril_bench.envs.atari_games import GAMES
from gabril_bench.registry import SuiteSpec, TaskSpec

VERSION = "v0"
VARIANTS = ("normal", "confounded")


def task_id(game: str, variant: str) -> str:
    return f"{game}-{variant}-{VERSION}"


TASKS = [
    TaskSpec(
        name=task_id(game, variant),
        version=VERSION,
        summary=f"Atari {game}, {variant} ("
        + ("previous action drawn on the frame" if variant == "confounded" else "unmodified frames")
        + "), official GABRIL protocol",
        factory="gabril_bench_tasks.atari.task:AtariTask",
        domain="atari",
        options={"game": game, "variant": variant},
        tags=("atari", variant),
    )
    for game in GAMES
    for variant in VARIANTS
]

SUITES = [
    SuiteSpec(name=f"atari-{variant}", version=VERSION,
              summary=f"the paper's 15 Atari games, {variant} variant (Table {'I' if variant == 'normal' else 'II'})",
              tasks=tuple(task_id(g, variant) for g in GAMES), seeds=tuple(range(8)), budget="paper")
    for variant in VARIANTS
]
