"""Where confounded policies look: ``gabril-bench report STORE --metrics digit-attention [--region R]``.

For every done cell of a confounded Atari task, the method's attention map (``Method.attention``: the final
activation map, bicubic to the frame size, Gaussian-smoothed, as ``gabril-bench explain`` renders it) on
``frames`` demonstration frames with the digit drawn (held-out samples with valid gaze first). Per cell: the
mean over frames of the share of attention mass inside a region (default: the confounder digit's box), and
of the Pearson correlation of attention with the human gaze mask. Per game, task and method: mean ± sd over
training seeds.

A region is ``ROW0:ROW1,COL0:COL1``: half-open pixel ranges of the frame, as Python slices (``56:73,8:32`` is
rows 56 to 72 and columns 8 to 31).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd

from ..envs.confound import GLYPH_SIZE, glyph_box
from ..errors import ConfigError
from .confounded_cells import confounded_cells, mean_sd, render_report, spread

#: ``(row0, row1, col0, col1)``, half-open.
Region = tuple[int, int, int, int]
#: Pixels added on every side of the glyphs' bounding box: the glyphs' strokes are antialiased and a
#: policy's smoothed map spreads past them, so the box is measured with this margin.
DIGIT_MARGIN = 3
#: The columns of :func:`region_attention_table`, in order.
COLUMNS = ["game", "task", "method", "seeds", "frames", "region", "region_area", "share_mean", "share_sd",
           "gaze_corr_mean", "gaze_corr_sd"]

_REGION = re.compile(r"^\s*(\d+)\s*:\s*(\d+)\s*,\s*(\d+)\s*:\s*(\d+)\s*$")


def digit_region(margin: int = DIGIT_MARGIN) -> Region:
    """The confounder digit's box: the bounding box of every glyph the confounder draws
    (:func:`gabril_bench.envs.confound.glyph_box`), ``margin`` pixels wider on each side, within the frame."""
    r0, r1, c0, c1 = glyph_box()
    return max(0, r0 - margin), min(GLYPH_SIZE, r1 + margin), max(0, c0 - margin), min(GLYPH_SIZE, c1 + margin)


def format_region(region: Region) -> str:
    """``ROW0:ROW1,COL0:COL1`` (the form :func:`parse_region` reads)."""
    return f"{region[0]}:{region[1]},{region[2]}:{region[3]}"


def parse_region(text: str | None, size: int = GLYPH_SIZE) -> Region:
    """``"ROW0:ROW1,COL0:COL1"`` -> a region of a ``size`` x ``size`` frame; ``None`` -> :func:`digit_region`.

    An empty, malformed or empty-area region, or one outside the frame, is one :class:`ConfigError` line.
    """
    if text is None:
        return digit_region()
    match = _REGION.match(text)
    fix = (f"pass --region ROW0:ROW1,COL0:COL1 with 0 <= ROW0 < ROW1 <= {size} and 0 <= COL0 < COL1 <= {size} "
           f"(half-open pixel ranges; the digit's box, the default, is {format_region(digit_region())}; the "
           f"whole frame is 0:{size},0:{size})")
    if not match:
        raise ConfigError(f"--region {text!r} is not ROW0:ROW1,COL0:COL1; {fix}")
    r0, r1, c0, c1 = (int(v) for v in match.groups())
    if not (0 <= r0 < r1 <= size and 0 <= c0 < c1 <= size):
        raise ConfigError(f"--region {text!r} is empty or outside the {size}x{size} frame; {fix}")
    return r0, r1, c0, c1


def region_share(att: np.ndarray, region: Region) -> np.ndarray:
    """Per frame, the share of the attention mass of ``att`` ``(N, H, W)`` that lies inside ``region``."""
    r0, r1, c0, c1 = region
    mass = att.reshape(len(att), -1).sum(axis=1)
    inside = att[:, r0:r1, c0:c1].reshape(len(att), -1).sum(axis=1)
    return inside / np.maximum(mass, 1e-12)  # an all-zero map has no mass anywhere: share 0


def region_attention_table(store, *, frames: int = 64, region: Region | None = None,
                           games: set[str] | None = None) -> pd.DataFrame:
    """One row per (game, task, method) of the store's confounded cells whose method has an attention map.

    ``attrs["no_attention"]``: the method labels left out because their method returns no attention map.
    """
    from .explain import alignment, attention_maps, demo_frames, load_policy, resolve_cell

    region = region or digit_region()
    per_seed, no_attention, bundles = [], set(), {}
    for cell in confounded_cells(store, games):
        # one task's demonstrations serve every cell trained on the same data (as `explain` shares them)
        ident = (cell.task, json.dumps(cell.spec.get("data"), sort_keys=True, default=str))
        if ident not in bundles:
            bundles[ident] = resolve_cell(cell.spec)
        bundle = bundles[ident]
        policy = load_policy(store.cell_dir(cell.key) / "policy.pt", store.root, demo_from=bundle)
        obs, gaze, _ = demo_frames(cell.spec, bundle, frames)
        att = attention_maps(policy, obs)
        if att is None:
            no_attention.add(cell.method)
            continue
        if region[1] > att.shape[1] or region[3] > att.shape[2]:
            raise ConfigError(f"--region {format_region(region)} lies outside the {att.shape[1]}x{att.shape[2]} "
                              f"frames of {cell.task}; pass a region inside them")
        pearson = float(np.nanmean([alignment(a, g)["pearson"] for a, g in zip(att, gaze)]))
        per_seed.append({"game": cell.game, "task": cell.task, "method": cell.method, "seed": cell.seed,
                         "frames": len(att), "share": float(np.mean(region_share(att, region))),
                         "pearson": pearson})
    area = (region[1] - region[0]) * (region[3] - region[2]) / GLYPH_SIZE ** 2
    rows = []
    for (game, task, method), block in pd.DataFrame(per_seed, columns=["game", "task", "method", "seed", "frames",
                                                                       "share", "pearson"]).groupby(
            ["game", "task", "method"], sort=True):
        share, share_sd = spread(block["share"])
        corr, corr_sd = spread(block["pearson"])
        rows.append({"game": game, "task": task, "method": method, "seeds": int(len(block)),
                     "frames": int(block["frames"].min()), "region": format_region(region), "region_area": area,
                     "share_mean": share, "share_sd": share_sd, "gaze_corr_mean": corr, "gaze_corr_sd": corr_sd})
    table = pd.DataFrame(rows, columns=COLUMNS)
    table.attrs["no_attention"] = sorted(no_attention)
    table.attrs["region"] = region
    return table


def render_region_attention(table: pd.DataFrame, *, fmt: str = "markdown") -> str:
    """The table of :func:`region_attention_table` as markdown, LaTeX, CSV or JSON."""
    from ..stats.columns import display_name

    region = table.attrs.get("region") or digit_region()
    name = "the digit's box" if tuple(region) == digit_region() else "the region"
    area = (region[1] - region[0]) * (region[3] - region[2]) / GLYPH_SIZE ** 2
    rows = [[str(r.game), display_name(r.method), str(r.seeds), mean_sd(r.share_mean, r.share_sd, 3),
             mean_sd(r.gaze_corr_mean, r.gaze_corr_sd, 3)] for r in table.itertuples()]
    frames = sorted({int(f) for f in table["frames"]})
    notes = [f"region: rows {region[0]}-{region[1] - 1}, columns {region[2]}-{region[3] - 1} of the "
             f"{GLYPH_SIZE}x{GLYPH_SIZE} frame ({format_region(region)}, {area:.0%} of it)",
             f"attention map as `gabril-bench explain` renders it, on {', '.join(map(str, frames)) or 'no'} "
             "demonstration frames with the digit drawn; mean ± sd over training seeds",
             "correlation with gaze: Pearson correlation of the attention map with the human gaze mask"]
    if table.attrs.get("no_attention"):
        notes.append("left out (the method has no attention map): "
                     + ", ".join(display_name(m) for m in table.attrs["no_attention"]))
    header = ["Game", "Method (confounded)", "seeds", f"attention share in {name}", "correlation with gaze"]
    return render_report(table, fmt=fmt, title=f"Attention in {name}, confounded policies", notes=notes,
                         header=header, rows=rows)
