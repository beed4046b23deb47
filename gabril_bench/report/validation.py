"""Held-out validation table: ``gabril-bench report STORE --metrics validation``.

Per task x method (the method label of the score tables: parameters and budget overrides kept apart), the
mean ± sd over training seeds of the final epoch's held-out metrics (see
:mod:`gabril_bench.training.validation`): Atari ``val_acc``, ``val_ce``, ``val_act_acc`` (of the action
``act()`` plays), ``val_majority_acc`` (the constant
most-frequent-action baseline), ``val_copy_acc`` (the copy ceiling: repeating the expert's previous action;
cells trained before it was logged show none) and ``val_gaze_alignment`` (Pearson of attention map and human gaze mask,
the measure of ``gabril-bench explain``); driving ``val_action_mse``, ``val_act_mse``, ``val_mean_action_mse`` (the constant
mean-action baseline) and ``val_gaze_alignment``. Values come from each done cell's ``status.json``
(``validation``), else from the last row of its ``train_log.csv``.

Cells whose method uses the pretrained gaze predictor also show that predictor's final held-out CC and KL
with human gaze and its epochs (``predictor_*``, :mod:`gabril_bench.pretrain.quality`); a row whose predictor
is undertrained by the rule of :func:`~gabril_bench.pretrain.quality.undertrained` (fewer than a tenth of
the official epochs, or CC below 0.45) is marked, with the rule in the notes. Cells whose method uses the
VQ-VAE show its held-out loss (``vqvae_val_loss``); a row whose VQ-VAE diverged
(:func:`~gabril_bench.pretrain.quality.vqvae_diverged`: no better than the mean frame) is marked too.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pandas as pd

from ..errors import ConfigError

#: (column, header) shown per domain, in order.
COLUMNS = {
    "atari": [("val_acc", "val acc"), ("val_ce", "val CE"), ("val_act_acc", "act() acc"),
              ("val_majority_acc", "majority acc"), ("val_copy_acc", "copy acc"),
              ("val_gaze_alignment", "gaze alignment")],
    "driving": [("val_action_mse", "val action MSE"), ("val_act_mse", "act() MSE"),
                ("val_mean_action_mse", "mean-action MSE"), ("val_gaze_alignment", "gaze alignment")],
}
#: The gaze predictor's columns, shown where a cell of the domain trained with one.
PREDICTOR_COLUMNS = [("predictor_val_cc", "predictor CC"), ("predictor_val_kl", "predictor KL"),
                     ("predictor_epochs", "predictor epochs"), ("predictor_cc_gain", "predictor CC gain, last epoch")]
#: The VQ-VAE's column, shown where a cell of the domain trained with one.
VQVAE_COLUMNS = [("vqvae_val_loss", "VQ-VAE held-out loss")]
ALL_METRICS = sorted({c for cols in COLUMNS.values() for c, _ in cols} | {"val_gaze_kl"}
                     | {c for c, _ in PREDICTOR_COLUMNS} | {c for c, _ in VQVAE_COLUMNS})
#: The mark of a row whose gaze predictor is undertrained.
UNDERTRAINED_MARK = "†"
#: The mark of a row whose VQ-VAE diverged.
DIVERGED_MARK = "‡"


def _float(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):  # None (a metric stored as null) or an empty CSV field
        return math.nan


def _from_log(path) -> dict[str, float]:
    """The ``val_*`` values of the last row of a ``train_log.csv`` ({} if none)."""
    if not path.is_file():
        return {}
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    return {k: _float(v) for k, v in rows[-1].items() if k.startswith("val_") and v not in (None, "")}


def validation_rows(store, keys: set[str] | None = None) -> pd.DataFrame:
    """One row per done cell (or only ``keys``): identity columns and its final ``val_*`` values.

    Cells without validation metrics (trained before they were logged) are left out; ``attrs["missing"]``
    counts them.
    """
    rows, missing = [], 0
    for key in store.iter_done():
        if keys is not None and key not in keys:
            continue
        spec = store.read_spec(key)
        values = store.read_status(key).get("validation") or _from_log(store.cell_dir(key) / "train_log.csv")
        if not values:
            missing += 1
            continue
        rows.append({"cell": key, "task": spec["task"], "domain": spec.get("domain", "atari"),
                     "method": spec["method"], "params_hash": spec["params_hash"],
                     "params": json.dumps(spec["params"], sort_keys=True),
                     "train": json.dumps(spec["train"], sort_keys=True) if spec.get("train") else "",
                     "train_seed": int(spec["seed"]), **{k: _float(values.get(k)) for k in ALL_METRICS}})
    df = pd.DataFrame(rows)
    df.attrs["missing"] = missing
    return df


def validation_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (domain, task, method label): ``seeds`` and ``<metric>_mean`` / ``<metric>_sd`` over training seeds.

    The sd is the sample standard deviation (ddof 1; NaN for one seed); NaN values (a metric a cell could
    not compute) are left out of the mean.
    """
    from ..stats.columns import method_columns, order_methods

    if rows.empty:
        return pd.DataFrame()
    rows = rows.assign(column=method_columns(rows))
    order = {label: i for i, label in enumerate(order_methods(rows["column"]))}
    out = []
    for (domain, task, column), block in rows.groupby(["domain", "task", "column"]):
        entry = {"domain": domain, "task": task, "method": column, "seeds": int(block["train_seed"].nunique())}
        for metric in ALL_METRICS:
            vals = block[metric].to_numpy(dtype=float)
            vals = vals[np.isfinite(vals)]
            entry[f"{metric}_mean"] = float(vals.mean()) if vals.size else math.nan
            entry[f"{metric}_sd"] = float(vals.std(ddof=1)) if vals.size > 1 else math.nan
        entry["predictor_flag"] = _predictor_flag(block, domain)
        entry["vqvae_flag"] = _vqvae_flag(block)
        out.append(entry)
    table = pd.DataFrame(out)
    table["_order"] = table["method"].map(order)
    return table.sort_values(["domain", "task", "_order"]).drop(columns="_order").reset_index(drop=True)


def _predictor_flag(block: pd.DataFrame, domain: str) -> str:
    """Why the block's gaze predictor is undertrained ("" if it is not, or if the block trained none)."""
    from ..pretrain.quality import undertrained

    reasons = []
    for cc, epochs, gain in zip(block["predictor_val_cc"], block["predictor_epochs"], block["predictor_cc_gain"]):
        why = undertrained(cc, epochs, domain, gain)
        if why and why not in reasons:
            reasons.append(why)
    return "; ".join(reasons)


def _vqvae_flag(block: pd.DataFrame) -> str:
    """Why the block's VQ-VAE diverged ("" if it did not, or if the block trained none)."""
    from ..pretrain.quality import vqvae_diverged

    reasons = {why for loss in block["vqvae_val_loss"] if (why := vqvae_diverged(loss))}
    return "; ".join(sorted(reasons))


def _has_vqvae(table: pd.DataFrame) -> bool:
    """Whether any row of ``table`` records a VQ-VAE's held-out loss (then its column is shown)."""
    col = table.get("vqvae_val_loss_mean")
    return col is not None and bool(np.isfinite(col.to_numpy(dtype=float)).any())


def _cell(mean: float, sd: float, pm: str, column: str = "") -> str:
    if not math.isfinite(mean):
        return "-"
    if column == "predictor_epochs":
        return f"{mean:g}"
    if column.startswith(("predictor_", "vqvae_")):  # one seed-1 artefact serves every policy seed: no spread
        return f"{mean:.3f}"
    return f"{mean:.3f}" + (f" {pm} {sd:.3f}" if math.isfinite(sd) else "")


def _has_predictor(table: pd.DataFrame) -> bool:
    """Whether any row of ``table`` trained with a gaze predictor (then its columns are shown)."""
    col = table.get("predictor_epochs_mean")
    return col is not None and bool(np.isfinite(col.to_numpy(dtype=float)).any())


def undertrained_note(mark: str = UNDERTRAINED_MARK) -> str:
    """The report's statement of the undertrained-predictor rule."""
    from ..pretrain.quality import MAX_LAST_GAIN, MIN_CC, MIN_EPOCH_FRACTION, OFFICIAL_EPOCHS

    official = ", ".join(f"{e} on {d}" for d, e in OFFICIAL_EPOCHS.items())
    return (f"{mark}: gaze predictor undertrained: its held-out CC still rose by more than {MAX_LAST_GAIN} in "
            f"its last epoch (a predictor without a curve: it trained fewer than {MIN_EPOCH_FRACTION:.0%} of the "
            f"official epochs, {official}), or its held-out CC is below {MIN_CC} (the weakest game of the "
            "Atari-HEAD gaze network); set its budget with `--predictor-epochs N`")


def render_validation(store, *, fmt: str = "markdown", keys: set[str] | None = None) -> str:
    """The validation report of a store's done cells (markdown, CSV or LaTeX)."""
    from ..stats.columns import display_name
    from .tables import _render

    if fmt not in ("markdown", "csv", "latex"):
        raise ConfigError(f"unknown format {fmt!r}; use markdown, csv or latex")
    rows = validation_rows(store, keys)
    missing = rows.attrs.get("missing", 0)
    if rows.empty:
        why = f" ({missing} done cells were trained before validation metrics were logged)" if missing else ""
        raise ConfigError(f"store {store.root} has no done cells with validation metrics{why}; run "
                          "`gabril-bench run` (or rerun old cells with --force)")
    table = validation_table(rows)
    if fmt == "csv":  # raw means and sds, only the metrics of the domains present
        metrics = sorted({c for d in table["domain"].unique() for c, _ in COLUMNS.get(d, COLUMNS["atari"])}
                         | {"val_gaze_kl"})
        if _has_predictor(table):
            metrics += [c for c, _ in PREDICTOR_COLUMNS]
        if _has_vqvae(table):
            metrics += [c for c, _ in VQVAE_COLUMNS]
        keep = ["domain", "task", "method", "seeds"] + [f"{m}_{s}" for m in metrics for s in ("mean", "sd")]
        if _has_predictor(table):
            keep.append("predictor_flag")
        if _has_vqvae(table):
            keep.append("vqvae_flag")
        return table[keep].to_csv(index=False)
    pm = "$\\pm$" if fmt == "latex" else "±"
    sections = []
    for domain, block in table.groupby("domain", sort=True):
        cols = list(COLUMNS.get(domain, COLUMNS["atari"]))
        predictor, vqvae = _has_predictor(block), _has_vqvae(block)
        if predictor:
            cols += PREDICTOR_COLUMNS
        if vqvae:
            cols += VQVAE_COLUMNS
        mark = "\\dag" if fmt == "latex" else UNDERTRAINED_MARK
        vq_mark = "\\ddag" if fmt == "latex" else DIVERGED_MARK
        header = ["Task", "Method", "seeds", *[h for _, h in cols]]
        body = [[str(r.task), display_name(r.method) + (f" {mark}" if r.predictor_flag else "")
                 + (f" {vq_mark}" if r.vqvae_flag else ""), str(r.seeds),
                 *[_cell(getattr(r, f"{c}_mean"), getattr(r, f"{c}_sd"), pm, c) for c, _ in cols]]
                for r in block.itertuples()]
        if fmt == "latex":
            body = [[c.replace("_", "\\_") for c in r] for r in body]
        text = _render(header, body, fmt, n_score_rows=len(body))
        notes = [f"held-out samples (the split's {'5 %' if domain == 'atari' else 'validation fraction'}), "
                 "final epoch; mean ± sd over training seeds",
                 "gaze alignment: Pearson correlation of the policy's attention map with the human gaze mask "
                 "on held-out frames with gaze (as `gabril-bench explain`)"]
        if predictor:
            notes.append("predictor CC / KL: the method's pretrained gaze predictor against human gaze on its "
                         "held-out frames (Pearson CC over pixels; KL(human gaze || predicted), nats), final "
                         "epoch; '-' where the method uses none, or its predictor was trained before this was "
                         "measured")
            notes.append(undertrained_note(mark))
            notes.extend(f"{mark} {r.task} / {display_name(r.method)}: {r.predictor_flag}" for r in block.itertuples()
                         if r.predictor_flag)
        if vqvae:
            from ..pretrain.quality import VQVAE_MAX_LOSS

            notes.append(f"VQ-VAE held-out loss: MSE(reconstruction) / Var(training frames) + quantiser loss on its "
                         f"held-out frames; {vq_mark}: diverged, at least {VQVAE_MAX_LOSS:g}, what reconstructing "
                         "every frame as the training mean scores: its codes and encoder carry nothing "
                         "(docs/methods.md, OREO)")
            notes.extend(f"{vq_mark} {r.task} / {display_name(r.method)}: {r.vqvae_flag}" for r in block.itertuples()
                         if r.vqvae_flag)
        if missing:
            notes.append(f"{missing} done cells without validation metrics (trained before they were logged) "
                         "are left out")
        title = f"Held-out validation, {domain}"
        if fmt == "markdown":
            sections.append(f"## {title}\n\n" + "".join(f"- {n}\n" for n in notes) + "\n" + text)
        else:
            sections.append(f"% {title}\n" + "".join(f"% {n}\n" for n in notes) + text)
    return "\n".join(sections)

