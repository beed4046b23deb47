"""The suites whose data ships with the package: ``quickstart`` (the README's main job) and ``ci``.

``quickstart``: Seaquest, BC on the normal and the confounded variant, two seeds, the ``starter`` budget, on
the embedded synthetic demonstrations (shipped pre-generated with the package). Sized by measurement to
finish within 10 minutes on a 2-core AVX2-only CPU, the slowest kind the project meets (README; the
measurements in docs/results/2026-12-24-quickstart-avx2.md). Seaquest, because BC beats uniform-random
play on it after a few hundred updates, where MsPacman needs about 1500.

``ci``: Breakout normal, 3 seeds, the ``ci`` budget: the regression gate of ``docs/ci-recipe.md``, sized to
run BC and one more method in about 5 minutes on a 2-core AVX2 CI runner, data included
(docs/results/2026-12-24-ci-grid-avx2.md).
"""

from gabril_bench.registry import SuiteSpec

QUICKSTART_GAMES = ("Seaquest",)
QUICKSTART_BUDGET = "starter"  # its data ships with the package (tasks/atari/synthetic/bundle.py)
#: Other shipped data: MsPacman at ``quick``, the game of the phenomenon study (docs/phenomenon.md).
EXTRA_BUNDLED = (("MsPacman", "quick"),)
CI_GAMES = ("Breakout",)  # BC's held-out accuracy rises fastest on it (docs/ci-recipe.md)
CI_BUDGET = "ci"
#: (game, budget) data sets shipped with the package (scripts/make_bundle.py builds them)
BUNDLED = (tuple((g, QUICKSTART_BUDGET) for g in QUICKSTART_GAMES) + EXTRA_BUNDLED
           + tuple((g, CI_BUDGET) for g in CI_GAMES))

SUITES = [
    SuiteSpec(
        name="quickstart",
        version="v1",
        summary="Seaquest: BC normal and confounded, 2 seeds, starter budget, synthetic data (10 min on 2 AVX2 cores)",
        tasks=tuple(f"{g}-{v}-v0" for g in QUICKSTART_GAMES for v in ("normal", "confounded")),
        # BC only: four cells fit the 10 minutes on an AVX2-only CPU; GABRIL's two confounded cells would add
        # a third round of cells (`--methods "bc,gabril[preset=reg]"` runs them).
        methods=("bc",),
        seeds=(0, 1),
        budget=QUICKSTART_BUDGET,
    ),
    SuiteSpec(
        name="ci",
        version="v0",
        summary="Breakout normal, 3 seeds, ci budget: the regression gate of docs/ci-recipe.md (shipped data)",
        tasks=tuple(f"{g}-normal-v0" for g in CI_GAMES),
        methods=("bc",),
        seeds=(0, 1, 2),
        budget=CI_BUDGET,
    ),
]
