"""The paper-regime calibration table: BC normal against BC confounded, per game and checkpoint.

Reads a result store filled by the calibration runs of ``experiments/paper_regime/README.md`` (BC only,
``--eval-every`` checkpoints) and prints, per game and evaluated epoch, the seed mean and spread of the
normal and the confounded BC, their ratio beside the paper's (Tables I-II), uniform-random play, the
degenerate flags and confounded BC's held-out accuracy beside the copy ceiling (the accuracy of predicting
a_t from a_(t-1) alone on the demonstrations). Only BC and data statistics enter it, by construction: the
script refuses a store that holds another method's cells, so no gaze method's score can steer a decision.

    python experiments/paper_regime/summarize.py --store STORE [--episodes-csv OUT.csv] [--json OUT.json]
        [--include-unfinished]

``--include-unfinished`` also reads the checkpoints that cells not yet done (still running, or cut off) have
evaluated so far, so that a study stopped part-way still gives its curve; the ``epochs`` column of the
per-episode rows then says how far each cell was meant to go.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from gabril_bench_tasks.atari.synthetic.action_stats import action_statistics

from gabril_bench.report.random_reference import random_scores
from gabril_bench.runner.data_request import cell_budget, data_request_for
from gabril_bench.runner.intermediate import read_intermediate
from gabril_bench.runner.store import ResultStore
from gabril_bench.stats.degenerate import cell_flags
from gabril_bench.stats.sizing import seeds_for_sd, seeds_needed, spread_components

#: The target of the calibration: the paper's per-game ratio within this distance.
RATIO_TOLERANCE = 0.15
#: Confounded BC's held-out accuracy counts as pinned at the copy ceiling within this distance of it.
PINNED_MARGIN = 0.02


def paper_ratios() -> dict[str, float]:
    """BC confounded / BC normal per game, from the paper's Tables I and II (shipped reference)."""
    ref = Path(__file__).resolve().parents[2] / "gabril_bench" / "report" / "reference" / "paper_tables.yaml"
    tables = yaml.safe_load(ref.read_text())["tables"]
    normal, confounded = tables["normal"]["scores"], tables["confounded"]["scores"]
    return {g: confounded[g]["bc"] / normal[g]["bc"] for g in normal if g in confounded}


def copy_ceiling(store: ResultStore, key: str) -> float:
    """Accuracy of predicting a_t from a_(t-1) on the cell's demonstrations (what the digit gives away)."""
    from gabril_bench import registry

    spec = store.read_spec(key)
    budget = cell_budget(spec)
    tspec = registry.tasks.get(spec["task"])
    # the runner's own request: a task's options (the ep<N> scaling tasks) override the budget's episode count
    task = tspec.load(budget.name)
    demo = task.load_demos(data_request_for(tspec, budget, None), progress=False)
    bounds = np.concatenate([[0], np.cumsum(demo.lengths)])
    episodes = [np.asarray(demo.actions[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    return float(action_statistics(episodes, task.info().num_actions)["prev_action_accuracy"])


def cell_rows(store: ResultStore, key: str, done: bool = True) -> pd.DataFrame:
    """Every evaluated checkpoint of a cell, with ``epoch``: the intermediate epochs, and the final one when the
    cell is ``done`` (a cell not done has only the intermediate checkpoints it has reached)."""
    inter = read_intermediate(store.cell_dir(key))
    if done:
        final = store.read_episodes(key).copy()
        final["epoch"] = cell_budget(store.read_spec(key)).epochs
        rows = pd.concat([inter[inter["epoch"] != final["epoch"].iloc[0]], final], ignore_index=True) if len(inter) else final
    else:
        rows = inter.copy()
    rows["cell"] = key
    return rows


def unfinished_keys(store: ResultStore, done: set[str]) -> list[str]:
    """Cells not in ``done`` that have evaluated at least one intermediate checkpoint."""
    return [k for k in store.keys() if k not in done and not read_intermediate(store.cell_dir(k)).empty]


def seeds_for_difference(part: pd.DataFrame, difference: float = 0.2, z: float = 2.0) -> float:
    """Training seeds per method needed so that a ``difference`` (fraction of this mean) between two methods
    with this spread is ``z`` standard errors of the difference of their seed means.

    The seed means' spread as measured (training seed and the episode noise of each seed's episodes
    together; ``protocol_table`` splits the two) goes into :func:`gabril_bench.stats.sizing.seeds_for_sd`.
    """
    per_seed = part.groupby("train_seed")["score"].mean()
    if len(per_seed) < 2:
        return math.nan
    seeds = seeds_for_sd(float(per_seed.mean()), float(per_seed.std(ddof=1)), difference=difference, z=z)
    return math.nan if seeds is None else float(seeds)


def _extra(value) -> dict:
    """An episode row's ``extra`` (a dict, or its JSON text in the stored files)."""
    if isinstance(value, dict):
        return value
    try:
        return json.loads(value) if isinstance(value, str) and value else {}
    except ValueError:
        return {}


def held_out_accuracy(store: ResultStore, key: str) -> dict[int, float]:
    """``{epoch: val_acc}`` from the cell's train_log.csv (epochs counted from 1)."""
    path = store.cell_dir(key) / "train_log.csv"
    if not path.is_file():
        return {}
    log = pd.read_csv(path)
    return {int(e): float(a) for e, a in zip(log["epoch"], log["val_acc"])}


def summarize(store_path: str, include_unfinished: bool = False) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(per-game-and-epoch table, all per-episode rows) of a BC-only calibration store; with
    ``include_unfinished``, also the checkpoints reached by cells that are not done."""
    store = ResultStore(store_path)
    done = list(store.iter_done())
    done_set = set(done)
    keys = done + (unfinished_keys(store, done_set) if include_unfinished else [])
    if not keys:
        raise SystemExit(f"{store_path}: no done cells; run the calibration first (experiments/paper_regime/README.md)")
    methods = {store.read_spec(k)["method"] for k in keys}
    if methods != {"bc"}:
        raise SystemExit(f"{store_path} holds cells of {sorted(methods - {'bc'})}: the calibration reads BC only, "
                         "so that no gaze method's score enters it; give a store of BC cells")
    rows = pd.concat([cell_rows(store, k, done=k in done_set) for k in keys], ignore_index=True)
    planned = {k: cell_budget(store.read_spec(k)).epochs for k in keys}
    rows["epochs"] = rows["cell"].map(planned)
    acc = {k: held_out_accuracy(store, k) for k in keys}
    rows["val_acc"] = [acc[c].get(int(e), math.nan) for c, e in zip(rows["cell"], rows["epoch"])]
    rows["variant"] = rows["task"].str.extract(r"-(normal|confounded)")[0]
    # the game and its data setting (Phoenix, Phoenix-ep20): a store may hold both, and each is its own row
    rows["setting"] = rows["task"].str.replace(r"-(normal|confounded)", "", regex=True).str.replace(r"-v\d+$", "", regex=True)
    rows["repeat_rate"] = [_extra(e).get("action_repeat_rate", math.nan) for e in rows.get("extra", [None] * len(rows))]
    random = random_scores(Path(store_path), rows.drop_duplicates(["cell", "episode"]))
    ceilings: dict[str, float] = {}
    paper = paper_ratios()
    table = []
    for (setting, epoch), block in rows.groupby(["setting", "epoch"]):
        game = block["game"].iloc[0]
        entry: dict = {"game": setting, "epoch": int(epoch)}
        for variant in ("normal", "confounded"):
            part = block[block["variant"] == variant]
            per_seed = part.groupby("train_seed")["score"].mean()
            entry[f"{variant}_mean"] = float(per_seed.mean()) if len(per_seed) else math.nan
            entry[f"{variant}_sd"] = float(per_seed.std(ddof=1)) if len(per_seed) > 1 else math.nan
            entry[f"{variant}_seeds"] = int(len(per_seed))
            entry[f"{variant}_flags"] = sorted({f for _, c in part.groupby("cell") for f in cell_flags(c)})
            entry[f"{variant}_val_acc"] = float(part.groupby("cell")["val_acc"].first().mean()) if len(part) else math.nan
            entry[f"{variant}_seeds_for_20pct"] = seeds_for_difference(part)
            entry[f"{variant}_repeat_rate"] = float(part["repeat_rate"].mean()) if len(part) else math.nan
        conf_cells = block[block["variant"] == "confounded"]["cell"].unique()
        if setting not in ceilings and len(conf_cells):
            ceilings[setting] = copy_ceiling(store, conf_cells[0])
        entry["copy_ceiling"] = ceilings.get(setting, math.nan)
        entry["random"] = random.get(game, (math.nan, 0))[0]
        entry["ratio"] = entry["confounded_mean"] / entry["normal_mean"] if entry["normal_mean"] else math.nan
        entry["paper_ratio"] = paper.get(game, math.nan)
        entry["on_target"] = bool(
            abs(entry["ratio"] - entry["paper_ratio"]) <= RATIO_TOLERANCE
            and entry["confounded_mean"] > entry["random"] and entry["normal_mean"] > entry["random"]
            and not entry["normal_flags"] and not entry["confounded_flags"]
            and entry["confounded_val_acc"] < entry["copy_ceiling"] - PINNED_MARGIN)
        table.append(entry)
    return pd.DataFrame(table), rows


def markdown(table: pd.DataFrame) -> str:
    """The table as markdown, one row per game and epoch."""
    head = ("| game | epoch | BC normal | BC confounded | ratio | paper | random | conf. held-out acc / copy ceiling "
            "| repeat rate at evaluation (normal / conf.) | flags | seeds for 20 % (normal / conf.) | on target |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in table.itertuples():
        flags = ", ".join([f"normal: {f}" for f in r.normal_flags] + [f"conf.: {f}" for f in r.confounded_flags]) or "-"
        lines.append(f"| {r.game} | {r.epoch} | {r.normal_mean:.1f} ± {r.normal_sd:.1f} ({r.normal_seeds}) "
                     f"| {r.confounded_mean:.1f} ± {r.confounded_sd:.1f} ({r.confounded_seeds}) | {r.ratio:.2f} "
                     f"| {r.paper_ratio:.2f} | {r.random:.1f} | {r.confounded_val_acc:.3f} / {r.copy_ceiling:.3f} "
                     f"| {r.normal_repeat_rate:.2f} / {r.confounded_repeat_rate:.2f} | {flags} | {r.normal_seeds_for_20pct:.0f} / {r.confounded_seeds_for_20pct:.0f} "
                     f"| {'yes' if r.on_target else 'no'} |")
    return "\n".join(lines)


#: Evaluation episodes per seed for which :func:`protocol_table` gives the seeds a comparison needs.
EPISODE_OPTIONS = (8, 16, 32)


def protocol_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per game, variant and evaluated epoch: the spread split into its training-seed and evaluation-episode
    parts (stats/sizing.py), and the seeds per method a 20 % difference needs at each of EPISODE_OPTIONS."""
    out = []
    for (game, variant, epoch), part in rows.groupby(["setting", "variant", "epoch"]):
        try:
            spread = spread_components(part)
        except ValueError:
            continue
        entry = {"game": game, "variant": variant, "epoch": int(epoch), "mean": spread.mean,
                 "seed_sd": spread.seed_sd, "episode_sd": spread.episode_sd, "seeds": spread.seeds}
        for episodes in EPISODE_OPTIONS:
            entry[f"seeds_at_{episodes}"] = seeds_needed(spread, episodes)
        out.append(entry)
    return pd.DataFrame(out)


def protocol_markdown(table: pd.DataFrame) -> str:
    """The protocol table as markdown."""
    options = " | ".join(f"seeds at {e} ep." for e in EPISODE_OPTIONS)
    lines = [f"| game | variant | epoch | mean | seed sd | episode sd | {options} |",
             "|---|---|---|---|---|---|" + "---|" * len(EPISODE_OPTIONS)]
    for r in table.to_dict("records"):
        needed = " | ".join("-" if r[f"seeds_at_{e}"] is None or pd.isna(r[f"seeds_at_{e}"]) else f"{r[f'seeds_at_{e}']:.0f}"
                            for e in EPISODE_OPTIONS)
        lines.append(f"| {r['game']} | {r['variant']} | {r['epoch']} | {r['mean']:.1f} | {r['seed_sd']:.1f} "
                     f"| {r['episode_sd']:.1f} | {needed} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--store", required=True, help="result store of the BC calibration cells")
    p.add_argument("--episodes-csv", default=None, help="also write every per-episode row (all checkpoints) here")
    p.add_argument("--json", default=None, help="also write the table as JSON here")
    p.add_argument("--include-unfinished", action="store_true",
                   help="also read the checkpoints of cells not done yet (running, or cut off)")
    args = p.parse_args(argv)
    table, rows = summarize(args.store, include_unfinished=args.include_unfinished)
    print(markdown(table))
    print()
    print(protocol_markdown(protocol_table(rows)))
    if args.episodes_csv:
        cols = [c for c in ("game", "variant", "task", "train_seed", "epoch", "episode", "eval_seed", "score", "length",
                            "top_action", "top_action_share", "repeat_rate", "val_acc", "budget", "epochs", "cell") if c in rows.columns]
        rows.sort_values(["game", "variant", "train_seed", "epoch", "episode"])[cols].to_csv(args.episodes_csv, index=False)
    if args.json:
        Path(args.json).write_text(json.dumps(json.loads(table.to_json(orient="records")), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
