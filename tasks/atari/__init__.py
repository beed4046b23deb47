"""Atari tasks: the paper's 15 games x {normal, confounded}, plus the atari-normal/atari-confounded suites.

Light module: specs only. The task objects live in :mod:`gabril_bench_tasks.atari.task`.
"""

from gabril_bench.envs.atari_games import GAMES
from gabril_bench.registry import SuiteSpec, TaskSpec

from .expert_presets import EXPERT_PRESETS, expert_overrides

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

#: The games on which the ``paper-cpu`` budget puts BC in the paper's regime (confounded BC keeping the paper's
#: share of normal BC, above uniform-random play), calibrated with BC and data statistics only (docs/budgets.md).
PAPER_CPU_GAMES = ("MsPacman", "Seaquest", "Assault")
SUITES.append(SuiteSpec(
    name="paper-cpu", version=VERSION,
    summary="the paper's regime on a CPU: " + ", ".join(PAPER_CPU_GAMES) + " normal and confounded, every method "
            "and GABRIL at reg, 3 seeds, paper-cpu budget",
    tasks=tuple(task_id(g, v) for g in PAPER_CPU_GAMES for v in VARIANTS),
    # GABRIL twice: at its default (the official Atari teacher target) and at `reg` (the human-mask target)
    methods=("all", "gabril[preset=reg]"), seeds=(0, 1, 2), budget="paper-cpu"))


# ---------------------------------------------------------------------------------------------------
# Scaling studies (the paper's Fig. 5): GABRIL vs the amount of gaze and of gaze-included data.
#
# * gaze fraction: all demonstration episodes are used, but only the first ``f`` of the shuffled training
#   frames keep their gaze (``gaze_fraction`` option; the engine's official rule), f in GAZE_FRACTIONS.
#   Ids: ``<Game>-<variant>-gaze<f>-v0``, e.g. ``DemonAttack-confounded-gaze0.4-v0``.
# * episodes: the first ``n`` gaze-included demonstration episodes (``num_episodes`` option), n in
#   ``episode_counts(game)`` (powers of two up to the game's data, plus the whole set; capped by the data
#   actually present). Ids: ``<Game>-<variant>-ep<n>-v0``, e.g. ``Seaquest-confounded-ep8-v0``.
#
# Registered for all 15 games and both variants (select with globs, e.g. ``'Alien-normal-gaze*'``); the
# suites ``atari-gaze-fraction`` and ``atari-episodes`` hold the paper's two games, DemonAttack and Seaquest.
# The paper's caption (Fig. 5) does not name the variant; the suites use the confounded one, where gaze
# matters most; the normal-variant ids exist for the same study on unconfounded frames.
# ---------------------------------------------------------------------------------------------------
GAZE_FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)
SCALING_GAMES = ("DemonAttack", "Seaquest")
SCALING_VARIANT = "confounded"
SCALING_KINDS = ("gaze_fraction", "episodes")


def episode_counts(game: str) -> tuple[int, ...]:
    """1, 2, 4, ... below the game's episode count, then the whole set (20; Seaquest 50)."""
    from gabril_bench.envs.atari_games import MAX_EPISODES

    top = MAX_EPISODES.get(game, 20)
    counts, n = [], 1
    while n < top:
        counts.append(n)
        n *= 2
    return (*counts, top)


def scaling_task_id(game: str, variant: str, kind: str, value: float) -> str:
    if kind == "gaze_fraction":
        return f"{game}-{variant}-gaze{float(value):.1f}-{VERSION}"
    if kind == "episodes":
        return f"{game}-{variant}-ep{int(value)}-{VERSION}"
    raise ValueError(f"unknown scaling kind {kind!r}; use one of {SCALING_KINDS}")


def scaling_tasks(game: str, kind: str, variant: str = SCALING_VARIANT,
                  values: tuple[float, ...] | None = None) -> list[TaskSpec]:
    """Task specs of one scaling study for ``game`` (``kind``: ``gaze_fraction`` or ``episodes``).

    ``values`` picks other fractions/counts (register the returned specs with
    ``gabril_bench.registry.tasks.register`` when they are not among the built-in ones).
    """
    if kind not in SCALING_KINDS:
        raise ValueError(f"unknown scaling kind {kind!r}; use one of {SCALING_KINDS}")
    if values is None:
        values = GAZE_FRACTIONS if kind == "gaze_fraction" else episode_counts(game)
    specs = []
    for value in values:
        if kind == "gaze_fraction":
            options = {"game": game, "variant": variant, "gaze_fraction": float(value),
                       "scaling": {"kind": kind, "value": float(value)}}
            what = f"all demonstrations, gaze on {100 * float(value):.0f}% of the training frames"
        else:
            options = {"game": game, "variant": variant, "num_episodes": int(value), "gaze_fraction": 1.0,
                       "scaling": {"kind": kind, "value": int(value)}}
            what = f"the first {int(value)} gaze-included demonstration episodes"
        specs.append(TaskSpec(
            name=scaling_task_id(game, variant, kind, value), version=VERSION,
            summary=f"Atari {game}, {variant}: {what} (Fig. 5 scaling study)",
            factory="gabril_bench_tasks.atari.task:AtariTask", domain="atari", options=options,
            tags=("atari", variant, "scaling", kind),
        ))
    return specs


TASKS += [spec for game in GAMES for variant in VARIANTS for kind in SCALING_KINDS
          for spec in scaling_tasks(game, kind, variant)]

SUITES += [
    SuiteSpec(name="atari-gaze-fraction", version=VERSION,
              summary="Fig. 5a-b: GABRIL with gaze on 20-100% of the frames, DemonAttack and Seaquest (confounded)",
              tasks=tuple(t.name for g in SCALING_GAMES for t in scaling_tasks(g, "gaze_fraction")),
              methods=("bc", "gabril"), seeds=tuple(range(8)), budget="paper"),
    SuiteSpec(name="atari-episodes", version=VERSION,
              summary="Fig. 5c-d: GABRIL vs the number of gaze-included episodes, DemonAttack and Seaquest (confounded)",
              tasks=tuple(t.name for g in SCALING_GAMES for t in scaling_tasks(g, "episodes")),
              methods=("bc", "gabril"), seeds=tuple(range(8)), budget="paper"),
]


# ---------------------------------------------------------------------------------------------------
# Confounder randomness (the official ``--randomness``, default 0.0): in the confounded variant each
# sample shows a uniformly random action's digit with probability p instead of the previous action's,
# in the training data (drawn from the training seed) and at evaluation (from each episode's seed).
# Option ``randomness`` of a confounded task; ids ``<Game>-confounded-rand<p>-v0``. The 30 default tasks
# have no such option (p = 0), so their identities are unchanged.
# ---------------------------------------------------------------------------------------------------
RANDOMNESS_LEVELS = (0.1, 0.25, 0.5)


def randomness_task(game: str, randomness: float) -> TaskSpec:
    """The confounded ``game`` task whose digit is a random action's with probability ``randomness``."""
    p = float(randomness)
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"randomness must be in [0, 1], got {randomness}")
    return TaskSpec(
        name=f"{game}-confounded-rand{p:g}-{VERSION}", version=VERSION,
        summary=f"Atari {game}, confounded; the digit shows a random action with probability {p:g} "
                "(official --randomness)",
        factory="gabril_bench_tasks.atari.task:AtariTask", domain="atari",
        options={"game": game, "variant": "confounded", "randomness": p},
        tags=("atari", "confounded", "randomness"),
    )


TASKS += [randomness_task(game, p) for game in GAMES for p in RANDOMNESS_LEVELS]


# ---------------------------------------------------------------------------------------------------
# Gaze variants (does the gaze's content matter?): the same task with only its gaze rewritten before
# masks or a gaze predictor are built from it (gaze_variants.py): shifted in time by K steps
# (``shiftgaze+8``: where the expert looks 8 steps later) or pushed off the confounder digit's region
# (``offdigitgaze``). Option ``gaze_variant``; ids ``<Game>-<variant>-<shiftgaze+K|offdigitgaze[M]>-v0``.
# Registered for the confounded variant of every game; :func:`gaze_variant_task` makes any other.
# The ``gaze-content`` suite runs GABRIL at ``reg`` (the human-mask target) on the ``paper-cpu`` games.
# ---------------------------------------------------------------------------------------------------
GAZE_VARIANTS = ("shift:-8", "shift:+8", "off-digit")


def gaze_variant_task(game: str, variant: str, gaze_variant: str) -> TaskSpec:
    """The ``game``/``variant`` task whose gaze is rewritten by ``gaze_variant`` (e.g. ``"shift:+8"``)."""
    from .gaze_variants import parse_gaze_variant

    rewrite = parse_gaze_variant(gaze_variant)
    what = (f"gaze shifted by {rewrite.amount:+d} steps" if rewrite.kind == "shift"
            else f"gaze pushed {rewrite.amount} px off the digit's region")
    return TaskSpec(
        name=f"{game}-{variant}-{rewrite.id_part}-{VERSION}", version=VERSION,
        summary=f"Atari {game}, {variant}; {what} (frames, actions and split as the plain task)",
        factory="gabril_bench_tasks.atari.task:AtariTask", domain="atari",
        options={"game": game, "variant": variant, "gaze_variant": rewrite.text},
        tags=("atari", variant, "gaze-variant"), setting=f"gaze={rewrite.text}",
    )


TASKS += [gaze_variant_task(game, "confounded", v) for game in GAMES for v in GAZE_VARIANTS]

SUITES.append(SuiteSpec(
    name="gaze-content", version=VERSION,
    summary="does the gaze's content matter? GABRIL at reg on " + ", ".join(PAPER_CPU_GAMES)
            + " confounded, with the recorded gaze and with it shifted -8/+8 steps or pushed off the digit; "
              "3 seeds, paper-cpu budget",
    tasks=tuple(name for g in PAPER_CPU_GAMES
                for name in (task_id(g, "confounded"),
                             *(gaze_variant_task(g, "confounded", v).name for v in GAZE_VARIANTS))),
    methods=("gabril[preset=reg]",), seeds=(0, 1, 2), budget="paper-cpu"))


# ---------------------------------------------------------------------------------------------------
# Expert presets (a lever of the paper's regime): the synthetic data regenerated by an expert that holds
# its keys for shorter runs (expert_presets.py), so the previous action's digit gives less away. Normal
# and confounded tasks of every game, option ``expert``; ids ``<Game>-<variant>-<preset>-v0``, e.g.
# ``MsPacman-confounded-hold3-v0``. Synthetic data only: a task refuses to run on real files.
# ---------------------------------------------------------------------------------------------------
def expert_task(game: str, variant: str, preset: str) -> TaskSpec:
    """The ``game``/``variant`` task on synthetic data from the expert preset ``preset`` (e.g. ``"hold3"``)."""
    overrides = expert_overrides(preset)  # an unknown preset fails here, naming the known ones
    return TaskSpec(
        name=f"{game}-{variant}-{preset}-{VERSION}", version=VERSION,
        summary=f"Atari {game}, {variant}; synthetic demonstrations of the '{preset}' expert "
                f"({', '.join(f'{k}={v}' for k, v in overrides.items())})",
        factory="gabril_bench_tasks.atari.task:AtariTask", domain="atari",
        options={"game": game, "variant": variant, "expert": preset},
        tags=("atari", variant, "expert", preset),
    )


TASKS += [expert_task(g, v, p) for p in EXPERT_PRESETS for g in GAMES for v in VARIANTS]
