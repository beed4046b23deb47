"""Degenerate results in the report's tables: the flagged entries of a table and the footnote that explains
its markers (the flags themselves: :mod:`gabril_bench.stats.degenerate`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from ..stats.degenerate import describe, flag_cells, group_flags, meanings

__all__ = ["EntryFlags", "entry_flags", "footnote"]


@dataclass
class EntryFlags:
    """The flags behind one report entry (a task's row x a method column)."""

    cells: list[tuple[int, str, list[str]]] = field(default_factory=list)  # (train seed, cell key, flags)
    group: list[str] = field(default_factory=list)  # over all episodes of all seeds
    seeds: int = 0

    @property
    def flags(self) -> list[str]:
        """Every flag of the entry, each once."""
        seen = [f for _, _, flags in self.cells for f in flags] + self.group
        return sorted(set(seen))


def entry_flags(df) -> dict[tuple[str, str, str], EntryFlags]:
    """The flagged entries of a per-episode frame, keyed by (variant, game, method column) as the tables are."""
    from ..stats.columns import method_columns

    if df.empty:
        return {}
    df = df.assign(column=method_columns(df))
    by_cell = flag_cells(df)
    out: dict[tuple[str, str, str], EntryFlags] = {}
    for (variant, game, column), block in df.groupby(["variant", "game", "column"], sort=True):
        members = block[["cell", "train_seed"]].drop_duplicates()
        cells = sorted((int(seed), str(key), by_cell[str(key)]) for key, seed in members.itertuples(index=False)
                       if by_cell.get(str(key)))
        group = group_flags(block)
        if cells or group:
            out[(str(variant), str(game), str(column))] = EntryFlags(cells, group, int(members["train_seed"].nunique()))
    return out


def footnote(entries: Mapping[tuple[str, str, str], EntryFlags], fmt: str = "markdown") -> str:
    """The text under a table that explains its markers: what the flags mean and which cells carry them."""
    from ..stats.columns import display_name
    from .tables import marker

    if not entries:
        return ""
    used = {f for e in entries.values() for f in e.flags}
    head = (f"{marker(fmt)} degenerate results, averaged into the table as they are (check them before trusting "
            f"the score): {meanings(used)}.")
    lines = []
    for (variant, game, column), e in sorted(entries.items()):
        parts = [f"seed {seed}: {describe(flags)}" for seed, _, flags in e.cells]
        if e.group and e.seeds > 1:
            parts.append(f"all {e.seeds} seeds: {describe(e.group)}")
        where = f"{game} ({variant})" if variant else game
        lines.append(f"{where}, {display_name(column)}: " + "; ".join(parts))
    if fmt == "csv":
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow([])
        w.writerows([[head], *[[line] for line in lines]])
        return buf.getvalue()
    if fmt == "latex":
        esc = lambda t: "".join("\\" + ch if ch in "%&#_" else ch for ch in t)  # noqa: E731
        return ("\\par\\smallskip{\\footnotesize " + esc(head) + "\\\\\n"
                + "\\\\\n".join(esc(line) for line in lines) + "}\n")
    return "\n" + head + "\n\n" + "\n".join(f"- {line}" for line in lines) + "\n"
