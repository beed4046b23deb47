"""The suites whose data ships with the package: ``quickstart`` (the README's main job) and ``ci``.

``quickstart``: MsPacman, BC on the normal variant, BC and GABRIL on the confounded variant, two seeds, the
``quick`` budget, on the embedded synthetic demonstrations (shipped pre-generated with the package). Sized
to finish within 10 minutes on a 2-core CPU (README).

``ci``: Breakout normal, 3 seeds, the ``ci`` budget: the regression gate of ``docs/ci-recipe.md``, sized to
run BC and one more method in under 5 minutes on a 2-core CI runner, data included.
"""

from gabril_bench.registry import SuiteSpec

QUICKSTART_GAMES = ("MsPacman",)
QUICKSTART_BUDGET = "quick"  # its data ships with the package (gabril_bench/synthetic/bundle.py)
CI_GAMES = ("Breakout",)  # BC's held-out accuracy rises fastest on it (docs/ci-recipe.md)
CI_BUDGET = "ci"
#: (game, budget) data sets shipped with the package (scripts/make_bundle.py builds them)
BUNDLED = tuple((g, QUICKSTART_BUDGET) for g in QUICKSTART_GAMES) + tuple((g, CI_BUDGET) for g in CI_GAMES)

SUITES = [
    SuiteSpec(
        name="quickstart",
        version="v0",
        summary="MsPacman: BC normal, BC and GABRIL confounded, 2 seeds, quick budget, synthetic data",
        tasks=tuple(f"{g}-{v}-v0" for g in QUICKSTART_GAMES for v in ("normal", "confounded")),
        # GABRIL with the human-gaze target (the paper's description; preset `reg`): the official Atari default,
        # the Teacher target, first pretrains a gaze predictor, which doubles the quickstart's time on 2 cores.
        methods=("bc", "gabril[preset=reg]"),
        seeds=(0, 1),
        budget=QUICKSTART_BUDGET,
        # GABRIL on the normal variant is left out to fit the README's 10 minutes on 2 cores; run it with
        # `--methods bc,gabril` for the full cross product.
        pairs=("*-normal-v0:bc", "*-confounded-v0:bc", "*-confounded-v0:gabril"),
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
