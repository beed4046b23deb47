"""Confounded policies played without the digit: ``gabril-bench report STORE --metrics without-digit``.

Every done cell of a confounded Atari task is evaluated again in the *normal* environment (no previous-action
digit drawn), with the cell's own evaluation seeds (derived from its training seed) and, unless overridden,
its own episodes and step cap. A policy that learned the game from the screen but defers to the digit when it
is there plays reasonably here; one that learned nothing but the digit does not (docs/phenomenon.md).

Per game, task and method (the score tables' label): the mean over training seeds of each seed's mean
return, the sd over seeds, each seed's mean, and the action repeat rate (mean over seeds and episodes).
"""

from __future__ import annotations

import pandas as pd

from .confounded_cells import confounded_cells, mean_sd, render_report, spread

#: The columns of :func:`without_digit_table`, in order.
COLUMNS = ["game", "task", "method", "seeds", "episodes", "max_steps", "return_mean", "return_sd",
           "seed_returns", "repeat_rate"]


def without_digit_table(store, *, episodes: int | None = None, max_steps: int | None = None,
                        games: set[str] | None = None) -> pd.DataFrame:
    """One row per (game, task, method) of the store's confounded cells, evaluated without the digit.

    ``episodes`` / ``max_steps``: per training seed (default: each cell's own evaluation protocol).
    """
    import numpy as np

    from ..envs.vector_eval import evaluate_atari
    from ..runner.cell_context import resolve_cell
    from ..runner.restore import load_policy

    per_seed = []
    for cell in confounded_cells(store, games):
        n = int(episodes or cell.spec["eval"]["episodes"])
        cap = int(max_steps or cell.spec["eval"]["max_steps"])
        policy = load_policy(store.cell_dir(cell.key) / "policy.pt", store_root=store.root)
        results = evaluate_atari(policy, cell.game, episodes=n, seed=cell.seed, confounded=False,
                                 frame_stack=int(resolve_cell(cell.spec).info.obs_shape[0]),
                                 max_episode_steps=cap, progress=False)
        per_seed.append({"game": cell.game, "task": cell.task, "method": cell.method, "seed": cell.seed,
                         "episodes": n, "max_steps": cap, "score": float(np.mean([r.score for r in results])),
                         "repeat": float(np.mean([r.extra["action_repeat_rate"] for r in results]))})
    rows = []
    for (game, task, method), block in pd.DataFrame(per_seed).groupby(["game", "task", "method"], sort=True):
        block = block.sort_values("seed")
        mean, sd = spread(block["score"])
        rows.append({"game": game, "task": task, "method": method, "seeds": int(len(block)),
                     "episodes": int(block["episodes"].min()), "max_steps": int(block["max_steps"].max()),
                     "return_mean": mean, "return_sd": sd, "seed_returns": [float(s) for s in block["score"]],
                     "repeat_rate": float(block["repeat"].mean())})
    return pd.DataFrame(rows, columns=COLUMNS)


def render_without_digit(table: pd.DataFrame, *, fmt: str = "markdown") -> str:
    """The table of :func:`without_digit_table` as markdown, LaTeX, CSV or JSON."""
    from ..stats.columns import display_name

    rows = [[str(r.game), display_name(r.method), str(r.seeds),
             f"{mean_sd(r.return_mean, r.return_sd, 1)} ({', '.join(f'{s:.0f}' for s in r.seed_returns)})",
             f"{r.repeat_rate:.2f}"] for r in table.itertuples()]
    protocol = sorted({(int(e), int(m)) for e, m in zip(table["episodes"], table["max_steps"])})
    notes = ["policies trained on the confounded variant, evaluated in the normal environment (no digit drawn), "
             "with the cells' own evaluation seeds",
             "return: mean over training seeds of each seed's mean return ± sd over seeds (each seed's mean); "
             "repeat rate: share of steps that repeat the previous action",
             "episodes per seed and step cap: " + "; ".join(f"{e} of at most {m} steps" for e, m in protocol)]
    header = ["Game", "Method (trained confounded)", "seeds", "return without the digit", "repeat rate"]
    return render_report(table, fmt=fmt, title="Confounded policies without the digit", notes=notes,
                         header=header, rows=rows)
