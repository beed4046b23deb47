"""The synthetic gaze model on synthetic inputs (no emulator): dwell, blinks, range, target choice."""

from __future__ import annotations

import numpy as np
import pytest
from gabril_bench_tasks.atari.synthetic.gaze_model import GazeConfig, GazeModel, blobs


def _scene(t: int) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """A frame with a moving 'player' square and a moving 'enemy'; the control map marks the player."""
    frame = np.zeros((84, 84), np.uint8)
    px, py = 10 + (t % 60), 70
    ex, ey = 70 - (t % 50), 20
    frame[py - 2:py + 2, px - 2:px + 2] = 200
    frame[ey - 2:ey + 2, ex - 2:ex + 2] = 150
    ctrl = np.zeros((84, 84), np.uint8)
    ctrl[py - 2:py + 2, px - 4:px + 4] = 100
    return frame, ctrl, ((px + 0.5) / 84, (py + 0.5) / 84)


def _run(n: int, seed: int = 0, cfg: GazeConfig | None = None):
    model = GazeModel(cfg, seed=seed)
    prev = None
    out = []
    for t in range(n):
        frame, ctrl, player = _scene(t)
        out.append((model.step(frame, prev, ctrl), player))
        prev = frame
    return out


def _runs(values: np.ndarray) -> list[int]:
    change = np.flatnonzero(np.diff(values) != 0)
    edges = np.concatenate([[-1], change, [len(values) - 1]])
    return np.diff(edges).tolist()


def test_fixation_dwell_within_documented_range():
    cfg = GazeConfig()
    samples = _run(1500)
    fix = np.array([s.fixation for s, _ in samples])
    dwell = _runs(fix)[1:-1]  # drop the edges, which may be cut
    assert min(dwell) >= cfg.dwell_min and max(dwell) <= cfg.dwell_max
    # median 280 ms at 15 Hz = 4.2 samples: mean dwell 3-6 samples = 200-400 ms
    assert 3.0 <= np.mean(dwell) <= 6.0
    ms = 1000 * np.mean(dwell) / cfg.sample_rate_hz
    assert 200 <= ms <= 400


def test_blinks_are_short_runs_of_missing_samples():
    cfg = GazeConfig()
    samples = _run(2500, seed=1)
    valid = np.array([s.valid for s, _ in samples])
    missing = 1 - valid.mean()
    assert 0.015 <= missing <= 0.06
    runs = [r for r, v in zip(_runs(valid.astype(int)), _run_values(valid)) if not v]
    assert runs and max(runs) <= 2 * cfg.blink_max  # two blinks can touch
    assert np.mean(runs) >= cfg.blink_min


def _run_values(values: np.ndarray) -> list:
    change = np.flatnonzero(np.diff(values.astype(int)) != 0)
    starts = np.concatenate([[0], change + 1])
    return values[starts].tolist()


def test_gaze_in_unit_square_and_deterministic():
    a = _run(300, seed=3)
    b = _run(300, seed=3)
    c = _run(300, seed=4)
    xa = np.array([(s.x, s.y) for s, _ in a])
    assert ((xa >= 0) & (xa <= 1)).all()
    assert np.array_equal(xa, np.array([(s.x, s.y) for s, _ in b]))
    assert not np.array_equal(xa, np.array([(s.x, s.y) for s, _ in c]))


def test_gaze_follows_the_controllable_object_when_fixating_it():
    samples = _run(1200, seed=5)
    d = np.array([np.hypot(s.x - p[0], s.y - p[1]) for s, p in samples if s.kind == GazeModel.SELF and s.valid])
    assert len(d) > 200
    assert np.median(d) < 0.05  # noise ~0.015 plus pursuit lag
    # random points are ~0.4 away on average
    rng = np.random.default_rng(0)
    pts = rng.random((1200, 2))
    player = np.array([p for _, p in samples])
    assert np.median(np.hypot(*(pts - player).T)) > 5 * np.median(d)


def test_noise_level_matches_config():
    cfg = GazeConfig(noise_sd=0.02, offset_sd=0.0, pursuit_gain=1.0, p_self=1.0, p_object=0.0, p_scene=0.0,
                     blink_start=0.0, p_mid_saccade=0.0)
    model = GazeModel(cfg, seed=0)
    frame = np.zeros((84, 84), np.uint8)
    ctrl = np.zeros((84, 84), np.uint8)
    ctrl[40:44, 40:44] = 100
    xy = np.array([(s.x, s.y) for s in (model.step(frame, frame, ctrl) for _ in range(3000))])
    assert xy.std(axis=0) == pytest.approx([0.02, 0.02], rel=0.15)
    assert xy.mean(axis=0) == pytest.approx([42 / 84, 42 / 84], abs=0.005)


def test_blobs_merge_pieces_of_one_sprite():
    m = np.zeros((84, 84), bool)
    m[50:52, 10:12] = True
    m[50:52, 14:16] = True  # the other edge of a sprite that moved 4 px
    m[10:12, 70:72] = True
    assert len(blobs(m)) == 3
    merged = blobs(m, merge=2)
    assert len(merged) == 2
    big = max(merged, key=lambda b: b[2])
    assert big[0] == pytest.approx(13.0 / 84, abs=1e-6)  # columns 10, 11, 14, 15
