"""`gabril-bench report --metrics without-digit / digit-attention` on a real smoke store (``study_store``)."""

from __future__ import annotations

import io
import json
import shutil

import pandas as pd
import pytest

from gabril_bench.cli.main import main
from gabril_bench.envs.confound import glyph_box
from gabril_bench.report.region_attention import DIGIT_MARGIN, digit_region

WITHOUT_DIGIT = ["--metrics", "without-digit", "--episodes", "1", "--max-steps", "5"]
ATTENTION = ["--metrics", "digit-attention", "--frames", "4"]


def _report(store, *args: str, capsys) -> tuple[int, str, str]:
    rc = main(["report", str(store), *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_without_digit_rows_per_confounded_method_in_every_format(study_store, tmp_path, capsys):
    store, _ = study_store
    out = tmp_path / "out"
    rc, text, _ = _report(store, *WITHOUT_DIGIT, "--format", "csv", "--out", str(out), capsys=capsys)
    assert rc == 0
    table = pd.read_csv(io.StringIO(text.split("wrote ")[0]))
    assert list(table.columns) == ["game", "task", "method", "seeds", "episodes", "max_steps", "return_mean",
                                   "return_sd", "seed_returns", "repeat_rate"]
    # the normal-variant BC cells are not confounded: not here
    assert sorted(table["method"]) == ["bc", "gabril"] and set(table["task"]) == {"Breakout-confounded-v0"}
    assert set(table["seeds"]) == {2} and set(table["episodes"]) == {1} and set(table["max_steps"]) == {5}
    assert table["repeat_rate"].between(0, 1).all()
    assert sorted(p.name for p in out.iterdir()) == [
        "without-digit.csv", "without-digit.json", "without-digit.md", "without-digit.tex"]
    markdown = (out / "without-digit.md").read_text()
    assert "| Breakout | BC | 2 |" in markdown and "| Breakout | GABRIL | 2 |" in markdown
    rows = json.loads((out / "without-digit.json").read_text())
    assert len(rows) == 2 and all(len(r["seed_returns"]) == 2 for r in rows)


def test_digit_attention_defaults_to_the_confounder_digit_box(study_store, capsys):
    store, _ = study_store
    rc, text, _ = _report(store, *ATTENTION, "--json", capsys=capsys)
    assert rc == 0
    rows = json.loads(text)
    assert list(rows[0]) == ["game", "task", "method", "seeds", "frames", "region", "region_area", "share_mean",
                             "share_sd", "gaze_corr_mean", "gaze_corr_sd"]
    assert sorted(r["method"] for r in rows) == ["bc", "gabril"] and {r["seeds"] for r in rows} == {2}
    assert {r["region"] for r in rows} == {"56:73,8:32"}  # the box docs/phenomenon.md reports
    for r in rows:
        assert 0 < r["share_mean"] < 1 and -1 <= r["gaze_corr_mean"] <= 1


def test_digit_region_follows_the_glyphs_the_confounder_draws():
    r0, r1, c0, c1 = glyph_box()
    assert digit_region() == (r0 - DIGIT_MARGIN, r1 + DIGIT_MARGIN, c0 - DIGIT_MARGIN, c1 + DIGIT_MARGIN)


def test_a_region_covering_the_whole_frame_holds_all_attention(study_store, capsys):
    store, _ = study_store
    rc, text, _ = _report(store, *ATTENTION, "--region", "0:84,0:84", "--format", "csv", capsys=capsys)
    assert rc == 0
    table = pd.read_csv(io.StringIO(text))
    assert set(table["region"]) == {"0:84,0:84"} and table["region_area"].eq(1.0).all()
    assert table["share_mean"].to_numpy() == pytest.approx(1.0)


@pytest.mark.parametrize("region", ["", "rows", "56:73", "10:5,0:84", "0:85,0:84", "3:3,0:84", "-1:4,0:84"])
def test_a_bad_region_is_one_line_naming_the_fix(study_store, capsys, region):
    store, _ = study_store
    rc, text, err = _report(store, "--metrics", "digit-attention", f"--region={region}", capsys=capsys)
    assert rc == 2 and not text
    assert len(err.strip().splitlines()) == 1, err
    assert "--region" in err and "pass --region ROW0:ROW1,COL0:COL1" in err and "0:84,0:84" in err


@pytest.mark.parametrize("metric", [WITHOUT_DIGIT, ATTENTION])
def test_a_store_without_confounded_cells_says_so_in_one_line(study_store, tmp_path, capsys, metric):
    store, _ = study_store
    normal = tmp_path / "normal"
    (normal / "cells").mkdir(parents=True)
    for cell in (store / "cells").iterdir():  # a store of the normal cells only, merged by copying folders
        if json.loads((cell / "spec.json").read_text())["task"] == "Breakout-normal-v0":
            shutil.copytree(cell, normal / "cells" / cell.name)
    assert len(list((normal / "cells").iterdir())) == 2
    rc, text, err = _report(normal, *metric, capsys=capsys)
    assert rc == 2 and not text
    assert len(err.strip().splitlines()) == 1, err
    assert "has no done cells of a confounded Atari task" in err and "gabril-bench run --tasks" in err
