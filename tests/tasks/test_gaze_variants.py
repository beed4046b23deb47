"""Gaze variants: the same demonstrations with only their gaze rewritten (shifted in time, pushed off the digit).

What must hold: a variant changes the gaze and nothing else (frames, actions, lengths, the plain task's cell
identity), a shift never crosses an episode's border, pushed-off gaze leaves the widened digit box and gaze
elsewhere is untouched, a bad option text is refused with the forms it accepts, and a store's report puts the
variant's results in the plain game's row as a column of their own.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from gabril_bench_tasks.atari.gaze_variants import (
    DEFAULT_MARGIN_PX,
    FRAME_PX,
    GazeVariant,
    apply_gaze_variant,
    parse_gaze_variant,
    pushed_off_box,
    shifted_gaze,
)

from gabril_bench import registry
from gabril_bench.envs.confound import glyph_box
from gabril_bench.errors import ConfigError
from gabril_bench.runner.data_request import data_request_for
from gabril_bench.stats.columns import method_columns
from gabril_bench.testing import tiny_demo
from gabril_bench.testing.datasets import write_random_play_dataset
from gabril_bench.training.budgets import get_budget


@pytest.mark.parametrize("text, kind, amount, canonical", [
    ("shift:+8", "shift", 8, "shift:+8"), ("shift:8", "shift", 8, "shift:+8"), ("shift:-4", "shift", -4, "shift:-4"),
    ("off-digit", "off-digit", DEFAULT_MARGIN_PX, "off-digit:15"), ("off-digit:0", "off-digit", 0, "off-digit:0"),
])
def test_option_text_is_read_and_written_canonically(text, kind, amount, canonical):
    variant = parse_gaze_variant(text)
    assert (variant.kind, variant.amount, variant.text) == (kind, amount, canonical)
    assert parse_gaze_variant(variant.text) == variant


@pytest.mark.parametrize("text, names", [
    ("shift:0", "plain task"), ("shift:x", "whole number"), ("off-digit:-3", ">= 0"), ("blur:2", "unknown kind"),
    ("", "shift:K"), (8, "shift:K"),
])
def test_bad_option_text_is_refused_with_the_forms(text, names):
    with pytest.raises(ConfigError, match=names):
        parse_gaze_variant(text)


def test_a_shift_takes_the_gaze_of_the_same_episode_and_marks_the_rest_missing():
    xy = np.stack([np.arange(10, dtype=np.float32) / 10, np.zeros(10, np.float32)], axis=1)
    valid = np.ones(10, bool)
    valid[3] = False  # a blink at step 3 travels with its gaze
    lengths = np.array([6, 4])
    ahead, ok = shifted_gaze(xy, valid, lengths, 2)
    np.testing.assert_array_equal(ok, [1, 0, 1, 1, 0, 0, 1, 1, 0, 0])
    np.testing.assert_allclose(ahead[[0, 2, 3, 6, 7], 0], [0.2, 0.4, 0.5, 0.8, 0.9])
    behind, ok = shifted_gaze(xy, valid, lengths, -1)
    np.testing.assert_array_equal(ok, [0, 1, 1, 1, 0, 1, 0, 1, 1, 1])
    np.testing.assert_allclose(behind[[1, 2, 5, 7, 8, 9], 0], [0.0, 0.1, 0.4, 0.6, 0.7, 0.8])


def test_pushed_off_gaze_leaves_the_widened_box_and_other_gaze_stays():
    r0, r1, c0, c1 = glyph_box()
    margin = 5
    rng = np.random.default_rng(0)
    xy = rng.random((4000, 2)).astype(np.float32)
    valid = rng.random(4000) > 0.1
    out = pushed_off_box(xy, valid, (r0, r1, c0, c1), margin)
    px, py = out[:, 0] * FRAME_PX, out[:, 1] * FRAME_PX
    in_box = (px >= c0 - margin) & (px < c1 + margin) & (py >= r0 - margin) & (py < r1 + margin)
    assert not (in_box & valid).any()
    was_in = ((xy[:, 0] * FRAME_PX >= c0 - margin) & (xy[:, 0] * FRAME_PX < c1 + margin)
              & (xy[:, 1] * FRAME_PX >= r0 - margin) & (xy[:, 1] * FRAME_PX < r1 + margin))
    assert (was_in & valid).sum() > 50  # the draw did put gaze there
    untouched = ~(was_in & valid)
    np.testing.assert_array_equal(out[untouched], xy[untouched])
    assert ((out >= 0) & (out <= 1)).all()
    # a moved point lands on the nearest way out: about `margin` pixels from the box, never across the frame
    moved = was_in & valid
    assert np.abs(out[moved] - xy[moved]).max() * FRAME_PX <= max(r1 - r0, c1 - c0) + 2 * margin


def test_a_margin_that_covers_the_frame_is_refused():
    xy = np.array([[0.5, 0.5]], np.float32)
    with pytest.raises(ConfigError, match="whole frame"):
        pushed_off_box(xy, np.array([True]), glyph_box(), 90)


def test_a_variant_changes_the_gaze_and_nothing_else():
    demo = tiny_demo("atari", episodes=3, length=30, num_actions=6, seed=1)
    shifted = apply_gaze_variant(demo, GazeVariant("shift", 3))
    assert shifted.frames is demo.frames and shifted.actions is demo.actions
    np.testing.assert_array_equal(shifted.lengths, demo.lengths)
    assert not np.array_equal(shifted.gaze_xy, demo.gaze_xy)
    assert shifted.meta["gaze_variant"] == "shift:+3" and "gaze_variant" not in demo.meta


def test_the_task_applies_its_variant_and_keeps_the_plain_identity(tmp_path):
    write_random_play_dataset(tmp_path, "Breakout", episodes=2, max_steps=40)
    plain_spec = registry.tasks.get("Breakout-confounded-v0")
    variant_spec = registry.tasks.get("Breakout-confounded-shiftgaze+8-v0")
    assert variant_spec.options["gaze_variant"] == "shift:+8" and variant_spec.setting == "gaze=shift:+8"
    plain, varied = plain_spec.load("smoke"), variant_spec.load("smoke")
    request = data_request_for(plain_spec, get_budget("smoke"), str(tmp_path))
    plain_id = plain.data_identity(request)
    assert "gaze_variant" not in plain_id  # the 30 plain tasks keep their keys
    assert varied.data_identity(request) == {**plain_id, "gaze_variant": "shift:+8"}
    a, b = plain.load_demos(request, progress=False), varied.load_demos(request, progress=False)
    np.testing.assert_array_equal(a.frames, b.frames)
    np.testing.assert_array_equal(a.actions, b.actions)
    expected, ok = shifted_gaze(a.gaze_xy, a.gaze_valid, a.lengths, 8)
    np.testing.assert_array_equal(b.gaze_xy, expected)
    np.testing.assert_array_equal(b.gaze_valid, ok)


def test_every_confounded_game_has_the_registered_variants_and_the_suite_runs_them():
    names = set(registry.tasks.names())
    for game in ("MsPacman", "Seaquest", "Alien"):
        for part in ("shiftgaze-8", "shiftgaze+8", "offdigitgaze"):
            assert f"{game}-confounded-{part}-v0" in names
    suite = registry.suites.get("gaze-content")
    assert suite.budget == "paper-cpu" and suite.methods == ("gabril[preset=reg]",)
    assert "MsPacman-confounded-v0" in suite.tasks and "Seaquest-confounded-offdigitgaze-v0" in suite.tasks


def test_reports_give_a_variant_its_own_column_in_the_plain_row():
    rows = pd.DataFrame({
        "task": ["MsPacman-confounded-v0", "MsPacman-confounded-shiftgaze+8-v0", "MsPacman-confounded-shiftgaze+8-v0"],
        "method": ["gabril", "gabril", "gabril"], "domain": ["atari"] * 3,
        "params": [""] * 3, "train": ["", "", '{"epochs": 48}'],
    })
    assert method_columns(rows).tolist() == ["gabril", "gabril@gaze=shift:+8", "gabril@epochs=48,gaze=shift:+8"]
