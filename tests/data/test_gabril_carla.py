"""GABRIL CARLA episode folders: hand-written official files, ordering, grayscale, gaze validity, writer."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gabril_bench.data.gabril_carla import (
    gabril_carla_episode_dir,
    read_gabril_carla,
    write_gabril_carla_episode,
)
from gabril_bench.errors import DataFormatError, DataNotFoundError

H, W = 18, 32  # small frames; the reader accepts any size that all episodes share


def write_official(root, route, seed, t, *, gaze=None, stats=None):
    """One episode in the official layout, written with torch.save directly (not our writer).

    Frame pixels: R = 10*seed_index + t, G = route % 200, B = 3; actions[:, 0] = t, actions[:, 1] = route.
    """
    folder = gabril_carla_episode_dir(root, route, seed)
    folder.mkdir(parents=True)
    frames = np.zeros((t, H, W, 3), np.uint8)
    frames[..., 0] = (np.arange(t) + 10 * (seed - 200))[:, None, None]
    frames[..., 1] = route % 200
    frames[..., 2] = 3
    actions = np.zeros((t, 7), np.float32)
    actions[:, 0] = np.arange(t)
    actions[:, 1] = route
    torch.save(frames, folder / "observations.pt")
    torch.save({"actions": actions, "timestamps": [0.05 * i for i in range(t)]}, folder / "actions.pt")
    if gaze is None:
        gaze = [(0.1 + 0.01 * i, 0.2, i) for i in range(t)]
    torch.save(gaze, folder / "gaze.pt")
    if stats is not None:
        (folder / "stats.json").write_text(json.dumps(stats))
    return folder, frames


def test_route_major_order_and_alignment(tmp_path):
    for route in (3100, 24759):
        for seed, t in ((201, 4), (200, 3)):
            write_official(tmp_path, route, seed, t)
    demo = read_gabril_carla(tmp_path, routes=[24759, 3100])
    eps = [(e["route"], e["seed"]) for e in demo.meta["episodes"]]
    assert eps == [(24759, 200), (24759, 201), (3100, 200), (3100, 201)]
    assert demo.lengths.tolist() == [3, 4, 3, 4]
    assert demo.frames.shape == (14, H, W) and demo.frames.dtype == np.uint8
    for e, (route, seed) in enumerate(eps):
        sl = demo.episode_slice(e)
        t = np.arange(demo.lengths[e])
        assert (demo.actions[sl, 0] == t).all() and (demo.actions[sl, 1] == route).all()
        r = t + 10 * (seed - 200)
        assert (demo.frames[sl][:, 0, 0] == (r + route % 200 + 3) // 3).all()  # truncated plain mean
    assert demo.actions.dtype == np.float32 and not demo.discrete
    assert demo.meta["format"] == "gabril-carla" and demo.meta["domain"] == "driving"
    assert demo.meta["episodes"][1]["timestamps"] == pytest.approx([0, 0.05, 0.1, 0.15])
    assert demo.terminated[np.cumsum(demo.lengths) - 1].all()
    # default order: ascending route ids; seeds filter
    demo = read_gabril_carla(tmp_path, seeds=[201])
    assert [(e["route"], e["seed"]) for e in demo.meta["episodes"]] == [(3100, 201), (24759, 201)]


def test_grayscale_is_truncated_mean_not_luminance(tmp_path):
    folder, frames = write_official(tmp_path, 1, 200, 2)
    frames[0, 0, 0] = (255, 0, 1)  # mean 85.33 -> 85; luminance would give ~76
    frames[1, 0, 0] = (2, 2, 3)  # mean 2.33 -> 2
    torch.save(frames, folder / "observations.pt")
    demo = read_gabril_carla(tmp_path)
    assert demo.frames[0, 0, 0] == 85 and demo.frames[1, 0, 0] == 2
    rgb = read_gabril_carla(tmp_path, grayscale=False)
    np.testing.assert_array_equal(rgb.frames, frames)


def test_held_samples_used_by_default_as_the_official_loader(tmp_path):
    """Official utils.load_episode + train_bc: every recorded sample is gaze (is_valid_gaze all ones)."""
    gaze = [(0.5, 0.5, 0), (1.2, -0.1, 1), (1.2, -0.1, 1), (0.3, 0.4, 3), (0.3, 0.4, 3), (0.6, 0.7, 5)]
    write_official(tmp_path, 1, 200, 6, gaze=gaze)
    demo = read_gabril_carla(tmp_path)
    assert demo.gaze_valid.tolist() == [True] * 6 and demo.meta["held_gaze"] == "valid"
    np.testing.assert_allclose(demo.gaze_xy[1], [1.0, 0.0])
    np.testing.assert_allclose(demo.gaze_xy[4], [0.3, 0.4], rtol=1e-6)
    with pytest.raises(DataFormatError, match="held_gaze"):
        read_gabril_carla(tmp_path, held_gaze="drop")


def test_gaze_clipped_and_held_samples_invalid_option(tmp_path):
    gaze = [(0.5, 0.5, 0), (1.2, -0.1, 1), (1.2, -0.1, 1), (0.3, 0.4, 3), (0.3, 0.4, 3), (0.6, 0.7, 5)]
    write_official(tmp_path, 1, 200, 6, gaze=gaze)
    demo = read_gabril_carla(tmp_path, held_gaze="invalid")
    assert demo.gaze_valid.tolist() == [False, True, False, True, False, True]  # t=0 is the initial placeholder
    assert demo.meta["held_gaze"] == "invalid"
    np.testing.assert_allclose(demo.gaze_xy[1], [1.0, 0.0])
    np.testing.assert_allclose(demo.gaze_xy[4], [0.3, 0.4], rtol=1e-6)  # held coordinates kept


def test_gaze_valid_with_offset_step_counter(tmp_path):
    """A recorder whose counter starts at 1 still gives fresh samples as valid."""
    write_official(tmp_path, 1, 200, 3, gaze=[(0.1, 0.1, 1), (0.2, 0.2, 2), (0.2, 0.2, 2)])
    assert read_gabril_carla(tmp_path, held_gaze="invalid").gaze_valid.tolist() == [True, True, False]


def test_driving_score_from_stats(tmp_path):
    write_official(tmp_path, 1, 200, 2, stats={"_checkpoint": {"records": [{"scores": {"score_composed": 42.5}}]}})
    write_official(tmp_path, 1, 201, 2)
    demo = read_gabril_carla(tmp_path)
    assert demo.returns[0] == 42.5 and np.isnan(demo.returns[1])


@pytest.mark.parametrize("what", ["actions", "timestamps", "gaze"])
def test_inconsistent_lengths(tmp_path, what):
    folder, _ = write_official(tmp_path, 1, 200, 4)
    if what == "gaze":
        torch.save([(0.1, 0.1, 0)] * 3, folder / "gaze.pt")
    else:
        d = {"actions": np.zeros((4, 7), np.float32), "timestamps": [0.0] * 4}
        d[what] = d[what][:3]
        torch.save(d, folder / "actions.pt")
    with pytest.raises(DataFormatError, match=str(folder)):
        read_gabril_carla(tmp_path)


def test_bad_frames_and_missing_files(tmp_path):
    folder, _ = write_official(tmp_path, 1, 200, 2)
    torch.save(np.zeros((2, H, W), np.uint8), folder / "observations.pt")
    with pytest.raises(DataFormatError, match="observations.pt.*RGB"):
        read_gabril_carla(tmp_path)
    (folder / "gaze.pt").unlink()
    with pytest.raises(DataNotFoundError, match="gaze.pt"):
        read_gabril_carla(tmp_path)
    with pytest.raises(DataNotFoundError, match="route_7"):
        read_gabril_carla(tmp_path, routes=[7])
    with pytest.raises(DataNotFoundError, match="no route_"):
        read_gabril_carla(tmp_path / "route_1")


def test_nan_in_actions(tmp_path):
    folder, _ = write_official(tmp_path, 1, 200, 2)
    torch.save({"actions": np.full((2, 7), np.nan, np.float32), "timestamps": [0.0, 0.1]}, folder / "actions.pt")
    with pytest.raises(DataFormatError, match="NaN"):
        read_gabril_carla(tmp_path)


def test_writer_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (5, H, W, 3), dtype=np.uint8)
    actions = rng.random((5, 7)).astype(np.float32)
    gaze = np.array([(0.4, 0.5, 0), (0.4, 0.5, 0), (0.9, 0.1, 2), (0.3, 0.3, 3), (0.3, 0.3, 3)])
    folder = write_gabril_carla_episode(gabril_carla_episode_dir(tmp_path, 24759, 200), frames, actions, gaze,
                                        [0.05 * i for i in range(5)], stats={"score_composed": 80.0})
    # the official loader's view: plain objects of the documented types
    assert isinstance(torch.load(folder / "gaze.pt", weights_only=False), list)
    assert torch.load(folder / "actions.pt", weights_only=False)["actions"].dtype == np.float32
    demo = read_gabril_carla(tmp_path, grayscale=False)
    np.testing.assert_array_equal(demo.frames, frames)
    np.testing.assert_array_equal(demo.actions, actions)
    assert demo.gaze_valid.all() and demo.returns[0] == 80.0
    held = read_gabril_carla(tmp_path, held_gaze="invalid").gaze_valid
    assert held.tolist() == [True, False, True, True, False]
    assert sorted(p.name for p in folder.iterdir()) == ["actions.pt", "gaze.pt", "observations.pt", "stats.json"]
    with pytest.raises(DataFormatError, match="gaze"):
        write_gabril_carla_episode(tmp_path / "route_1" / "seed_1", frames, actions, gaze[:4], [0.0] * 5)
