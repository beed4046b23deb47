"""GABRIL Atari files: alignment against hand-written official dicts, validation, writer round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gabril_bench.data.demos import DemoSet
from gabril_bench.data.gabril_atari import (
    find_gabril_atari,
    gabril_atari_path,
    read_gabril_atari,
    require_gabril_atari,
    write_gabril_atari,
)
from gabril_bench.errors import DataFormatError, DataNotFoundError

LENGTHS = [5, 3, 7]


def official_dict(lengths=LENGTHS, gaze_cols: int = 3) -> dict[str, np.ndarray]:
    """The official layout written by hand: frame value = 50*e + t, t = 0..T_e (T_e is the terminal frame)."""
    obs, actions, gaze, term, trunc = [], [], [], [], []
    for e, t_e in enumerate(lengths):
        for t in range(t_e + 1):
            obs.append(np.full((84, 84), 50 * e + t, np.uint8))
        for t in range(t_e):
            actions.append((e + t) % 4)
            gaze.append([(t + 1) / 20, (e + 1) / 10] + [9.0] * (gaze_cols - 2))
            term.append(t == t_e - 1 and e != 1)
            trunc.append(t == t_e - 1 and e == 1)
    return {
        "observations": np.stack(obs), "actions": np.array(actions, np.int64), "steps": np.array(lengths),
        "terminateds": np.array(term), "truncateds": np.array(trunc),
        "episode-rewards": np.array([10.0, 20.0, 30.0]), "gaze_information": np.array(gaze, np.float32),
    }


def save(tmp_path, data, game="Breakout", n=3):
    path = gabril_atari_path(tmp_path, game, n)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(data, path)
    return path


def test_alignment_and_episode_boundaries(tmp_path):
    path = save(tmp_path, official_dict())
    demo = read_gabril_atari(path)
    assert demo.lengths.tolist() == LENGTHS and demo.num_steps == sum(LENGTHS)
    for e, t_e in enumerate(LENGTHS):
        sl = demo.episode_slice(e)
        frames = demo.frames[sl]
        assert frames.shape == (t_e, 84, 84)
        assert (frames[:, 0, 0] == [50 * e + t for t in range(t_e)]).all()  # terminal frame dropped
        assert (frames == frames[:, :1, :1]).all()
        assert demo.actions[sl].tolist() == [(e + t) % 4 for t in range(t_e)]
        np.testing.assert_allclose(demo.gaze_xy[sl, 0], [(t + 1) / 20 for t in range(t_e)], rtol=1e-6)
        np.testing.assert_allclose(demo.gaze_xy[sl, 1], (e + 1) / 10, rtol=1e-6)
    assert demo.gaze_valid.all()
    assert demo.returns.tolist() == [10.0, 20.0, 30.0]
    assert demo.truncated[demo.episode_slice(1)][-1] and demo.terminated[demo.episode_slice(2)][-1]
    assert demo.meta["game"] == "Breakout" and demo.meta["format"] == "gabril-atari"
    assert demo.meta["frame_skip"] == 4 and demo.meta["source"] == "human" and demo.meta["path"] == str(path)


def test_num_episodes_keeps_the_first(tmp_path):
    path = save(tmp_path, official_dict())
    demo = read_gabril_atari(path, num_episodes=2)
    assert demo.lengths.tolist() == LENGTHS[:2] and demo.frames[-1, 0, 0] == 50 + 2
    with pytest.raises(DataFormatError, match="asked for 4 episodes"):
        read_gabril_atari(path, num_episodes=4)


def test_game_folder_and_find(tmp_path):
    save(tmp_path, official_dict(), game="Seaquest", n=3)
    save(tmp_path, official_dict(), game="Seaquest", n=50)
    assert find_gabril_atari(tmp_path, "Seaquest").name == "num_episodes_50_fs4_human.pt"  # official count wins
    assert find_gabril_atari(tmp_path, "seaquest") is not None  # case-insensitive folder
    assert find_gabril_atari(tmp_path, "Pong") is None
    with pytest.raises(DataNotFoundError, match="num_episodes_20_fs4_human.pt"):
        require_gabril_atari(tmp_path, "Pong")
    assert read_gabril_atari(tmp_path / "Seaquest").meta["game"] == "Seaquest"


def test_missing_key(tmp_path):
    data = official_dict()
    del data["truncateds"]
    with pytest.raises(DataFormatError, match=r"missing key.*truncateds") as err:
        read_gabril_atari(save(tmp_path, data))
    assert "num_episodes_3_fs4_human.pt" in str(err.value)


def test_observations_without_reset_frames(tmp_path):
    data = official_dict()
    data["observations"] = data["observations"][:-3]
    with pytest.raises(DataFormatError, match="one extra reset frame per episode"):
        read_gabril_atari(save(tmp_path, data))


@pytest.mark.parametrize("key", ["actions", "terminateds", "truncateds", "gaze_information"])
def test_inconsistent_lengths(tmp_path, key):
    data = official_dict()
    data[key] = data[key][:-1]
    with pytest.raises(DataFormatError, match=key):
        read_gabril_atari(save(tmp_path, data))


def test_last_step_not_terminated(tmp_path):
    data = official_dict()
    data["terminateds"][LENGTHS[0] - 1] = False
    with pytest.raises(DataFormatError, match="episode 0 .*neither terminated nor truncated"):
        read_gabril_atari(save(tmp_path, data))


def test_gaze_out_of_range_is_clipped_by_default_as_the_official_loader(tmp_path):
    data = official_dict()
    data["gaze_information"][2, 0] = 1.3
    data["gaze_information"][4, 1] = -0.2
    path = save(tmp_path, data)
    demo = read_gabril_atari(path)  # official format, no sidecar: clip into [0, 1]
    assert demo.gaze_xy[2, 0] == 1.0 and demo.gaze_xy[4, 1] == 0.0 and demo.gaze_valid.all()
    assert demo.meta["missing_gaze"] == "clip" and demo.meta["gaze_clipped"] == 2


def test_gaze_out_of_range_refused_under_the_invalid_rule_unless_clipped(tmp_path):
    data = official_dict()
    data["gaze_information"][2, 0] = 1.3
    data["gaze_information"][4, 1] = -0.2
    path = save(tmp_path, data)
    with pytest.raises(DataFormatError, match=r"2 gaze sample\(s\) lie outside \[0, 1\].*step 2.*clip_gaze"):
        read_gabril_atari(path, missing_gaze="invalid")
    demo = read_gabril_atari(path, clip_gaze=True, missing_gaze="invalid")
    assert demo.gaze_xy[2, 0] == 1.0 and demo.gaze_xy[4, 1] == 0.0 and demo.gaze_valid.all()


def test_rounding_slack_passes(tmp_path):
    data = official_dict()
    data["gaze_information"] = data["gaze_information"].astype(np.float64)
    data["gaze_information"][0, 0] = 1 + 1e-7
    demo = read_gabril_atari(save(tmp_path, data))
    assert demo.gaze_xy[0, 0] == 1.0


def test_missing_gaze_is_clipped_by_default_on_the_official_format(tmp_path):
    """The official loader clips gaze into [0, 1]: a -1 "missing" value becomes 0, every frame has gaze."""
    data = official_dict()
    data["gaze_information"][[1, 6], 0] = -1
    data["gaze_information"][3, 1] = -5
    demo = read_gabril_atari(save(tmp_path, data))
    assert demo.gaze_valid.all()
    assert demo.gaze_xy[1, 0] == 0.0 and demo.gaze_xy[6, 0] == 0.0 and demo.gaze_xy[3, 1] == 0.0
    for step, col in ((1, 1), (6, 1), (3, 0)):  # the other coordinate is kept
        assert demo.gaze_xy[step, col] == np.float32(data["gaze_information"][step, col])


def test_missing_gaze_invalid_marking_option(tmp_path):
    data = official_dict()
    data["gaze_information"][[1, 6], 0] = -1
    data["gaze_information"][3, 1] = -5
    demo = read_gabril_atari(save(tmp_path, data), missing_gaze="invalid")
    assert np.flatnonzero(~demo.gaze_valid).tolist() == [1, 3, 6]
    assert (demo.gaze_xy[~demo.gaze_valid] == 0.5).all()
    assert demo.meta["missing_gaze"] == "invalid"


def test_files_we_write_declare_invalid_marking_and_read_back(tmp_path):
    data = official_dict()
    data["gaze_information"][[1, 6], 0] = -1
    path = save(tmp_path, data)
    demo = read_gabril_atari(path, missing_gaze="invalid")
    out = write_gabril_atari(demo, tmp_path / "copy" / "Breakout" / path.name)
    back = read_gabril_atari(out)  # no rule given: the sidecar's
    assert back.meta["missing_gaze"] == "invalid"
    np.testing.assert_array_equal(back.gaze_valid, demo.gaze_valid)


def test_nan_gaze(tmp_path):
    data = official_dict()
    data["gaze_information"][5, 1] = np.nan
    with pytest.raises(DataFormatError, match="NaN"):
        read_gabril_atari(save(tmp_path, data))


@pytest.mark.parametrize("bad", [np.zeros((18, 84, 84), np.float32), np.zeros((18, 84, 80), np.uint8),
                                 np.zeros((18, 84, 84, 3), np.uint8)])
def test_wrong_frames(tmp_path, bad):
    data = official_dict()
    data["observations"] = bad
    with pytest.raises(DataFormatError, match="uint8 \\(N, 84, 84\\)"):
        read_gabril_atari(save(tmp_path, data))


def test_sidecar_meta(tmp_path):
    path = save(tmp_path, official_dict())
    path.with_name(path.name + ".meta.json").write_text(json.dumps({"source": "synthetic", "generator": "v1"}))
    demo = read_gabril_atari(path)
    assert demo.meta["source"] == "synthetic" and demo.meta["generator"] == "v1"
    path.with_name(path.name + ".meta.json").write_text("{broken")
    with pytest.raises(DataFormatError, match="meta.json"):
        read_gabril_atari(path)


def _demo(valid=None) -> DemoSet:
    rng = np.random.default_rng(0)
    n = sum(LENGTHS)
    return DemoSet(frames=rng.integers(0, 255, (n, 84, 84), dtype=np.uint8), actions=rng.integers(0, 6, n),
                   gaze_xy=rng.random((n, 2)), gaze_valid=np.ones(n, bool) if valid is None else valid,
                   lengths=LENGTHS, returns=[1.0, 2.0, np.nan], meta={"source": "synthetic", "game": "Breakout",
                                                                     "seed": 3})


def test_writer_round_trip_with_final_frames(tmp_path):
    valid = np.ones(sum(LENGTHS), bool)
    valid[[0, 9]] = False
    demo = _demo(valid)
    final = np.full((3, 84, 84), 7, np.uint8)
    path = write_gabril_atari(demo, gabril_atari_path(tmp_path, "Breakout", 3), final_frames=final)
    back = read_gabril_atari(path)
    np.testing.assert_array_equal(back.frames, demo.frames)
    np.testing.assert_array_equal(back.actions, demo.actions)
    np.testing.assert_array_equal(back.gaze_valid, valid)
    np.testing.assert_allclose(back.gaze_xy[valid], demo.gaze_xy[valid])
    np.testing.assert_array_equal(back.returns[:2], [1.0, 2.0])
    assert np.isnan(back.returns[2]) and back.terminated[np.cumsum(LENGTHS) - 1].all()
    assert back.meta["source"] == "synthetic" and back.meta["seed"] == 3
    raw = torch.load(path, weights_only=False)  # the official loader's view of the file
    assert len(raw["observations"]) == sum(LENGTHS) + 3
    assert (raw["observations"][[5, 9, 17]] == 7).all()  # S_e + T_e + e
    assert (raw["gaze_information"][[0, 9]] == -1).all()
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name, path.name + ".meta.json"]


def test_writer_repeats_last_frame(tmp_path):
    demo = _demo()
    path = write_gabril_atari(demo, tmp_path / "x.pt")
    raw = torch.load(path, weights_only=False)
    np.testing.assert_array_equal(raw["observations"][5], demo.frames[4])


def test_writer_refuses_bad_input(tmp_path):
    with pytest.raises(DataFormatError, match="final_frames"):
        write_gabril_atari(_demo(), tmp_path / "x.pt", final_frames=np.zeros((2, 84, 84), np.uint8))
    demo = _demo()
    demo.terminated = np.zeros(demo.num_steps, bool)
    with pytest.raises(DataFormatError, match="neither terminated nor truncated"):
        write_gabril_atari(demo, tmp_path / "y.pt")
    assert not (tmp_path / "y.pt").exists()
    rgb = DemoSet(frames=np.zeros((2, 84, 84, 3), np.uint8), actions=np.zeros(2, np.int64), gaze_xy=np.zeros((2, 2)),
                  gaze_valid=np.ones(2, bool), lengths=[2], returns=[0.0])
    with pytest.raises(DataFormatError, match="84x84 grayscale"):
        write_gabril_atari(rgb, tmp_path / "z.pt")


def test_writer_accepts_official_dict(tmp_path):
    path = write_gabril_atari(official_dict(), tmp_path / "Alien" / "num_episodes_3_fs4_human.pt")
    assert read_gabril_atari(path).meta["game"] == "Alien"
