"""`gabril-bench data inspect` on every format, text and --json; errors as one line, exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import torch

# Builders of the real layouts, shared with the reader tests (tests/data is on sys.path under pytest).
from test_atari_head import make_trial
from test_gabril_atari import official_dict
from test_gabril_carla import write_official

from gabril_bench.cli.main import main
from gabril_bench.data.gabril_atari import gabril_atari_path


def run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_inspect_gabril_atari_text_and_json(tmp_path, capsys):
    path = gabril_atari_path(tmp_path, "Breakout", 3)
    path.parent.mkdir(parents=True)
    torch.save(official_dict(), path)
    code, out, _ = run(["data", "inspect", str(path)], capsys)
    assert code == 0
    assert "gabril-atari" in out and "Breakout" in out and "episodes:" in out and "gaze coverage" in out
    assert "100.0%" in out and "mean 20" in out
    for target in (path, path.parent):  # the file or the game folder
        code, out, _ = run(["data", "inspect", str(target), "--json"], capsys)
        info = json.loads(out)
        assert code == 0 and info["format"] == "gabril-atari" and info["episodes"] == 3 and info["frames"] == 15
        assert sum(info["action_counts"].values()) == 15 and info["source"] == "human"
    code, out, _ = run(["data", "inspect", str(tmp_path), "--game", "breakout", "--json", "--num-episodes", "2"], capsys)
    assert code == 0 and json.loads(out)["episodes"] == 2


def test_inspect_says_which_missing_gaze_rule_the_reader_used(tmp_path, capsys):
    path = gabril_atari_path(tmp_path, "Breakout", 3)
    path.parent.mkdir(parents=True)
    data = official_dict()
    data["gaze_information"][[1, 4], 0] = -1
    torch.save(data, path)
    code, out, _ = run(["data", "inspect", str(path)], capsys)
    assert code == 0
    lines = {line.split(":", 1)[0]: line.split(":", 1)[1].strip() for line in out.splitlines()}
    assert lines["missing gaze"].startswith("clip (as the official loader")
    assert lines["gaze clipped"] == "2 sample(s) moved into [0, 1]"
    assert "100.0% of frames have a gaze sample" in out
    code, out, _ = run(["data", "inspect", str(path), "--missing-gaze", "invalid"], capsys)
    lines = {line.split(":", 1)[0]: line.split(":", 1)[1].strip() for line in out.splitlines()}
    assert code == 0 and lines["missing gaze"].startswith("invalid (a value <= -1 marks")
    assert f"{100 * 13 / 15:.1f}% of frames have a gaze sample" in out


def test_inspect_relative_to_data_root(tmp_path, capsys, monkeypatch):
    path = gabril_atari_path(tmp_path, "Alien", 3)
    path.parent.mkdir(parents=True)
    torch.save(official_dict(), path)
    monkeypatch.chdir(tmp_path.parent)
    monkeypatch.setenv("GABRIL_BENCH_DATA", str(tmp_path))
    code, out, _ = run(["data", "inspect", "Alien", "--json"], capsys)
    assert code == 0 and json.loads(out)["game"] == "Alien"


def test_inspect_gabril_carla(tmp_path, capsys):
    for seed in (200, 201):
        write_official(tmp_path, 24759, seed, 3)
    code, out, _ = run(["data", "inspect", str(tmp_path)], capsys)  # a root: one row per route
    assert code == 0 and "gabril-carla" in out and "route_24759" in out and "seeds 200-201" in out
    code, out, _ = run(["data", "inspect", str(tmp_path), "--game", "24759"], capsys)  # one route in full
    assert code == 0 and "gabril-carla" in out and "7-d continuous" in out and "throttle" in out
    code, out, _ = run(["data", "inspect", str(tmp_path / "route_24759" / "seed_201"), "--json"], capsys)
    info = json.loads(out)
    assert code == 0 and info["episodes"] == 1 and info["action_dims"] == 7 and info["notes"]["domain"] == "driving"


def test_inspect_atari_head(tmp_path, capsys):
    folder = tmp_path / "breakout"
    folder.mkdir()
    make_trial(folder, "100_RZ_x", [(0, 1, 3, [16, 21])] * 8)
    code, out, _ = run(["data", "inspect", str(folder)], capsys)  # game from the folder name
    assert code == 0 and "atari-head" in out and "unmapped actions" in out
    code, out, _ = run(["data", "inspect", str(folder / "100_RZ_x.txt"), "--game", "Breakout", "--json"], capsys)
    info = json.loads(out)
    assert code == 0 and info["episodes"] == 1 and info["frames"] == 2 and info["action_counts"] == {"2": 2}
    other = tmp_path / "trials"
    folder.rename(other)
    code, _, err = run(["data", "inspect", str(other)], capsys)
    assert code == 2 and "--game" in err


def test_inspect_errors_are_one_line(tmp_path, capsys):
    path = tmp_path / "Breakout" / "num_episodes_3_fs4_human.pt"
    path.parent.mkdir()
    data = official_dict()
    data["steps"] = np.array([5, 3, 6])
    torch.save(data, path)
    code, out, err = run(["data", "inspect", str(path)], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1 and str(path) in err and "DataFormatError" not in err
    (tmp_path / "junk").mkdir()
    code, _, err = run(["data", "inspect", str(tmp_path / "junk")], capsys)
    assert code == 2 and "cannot tell the data format" in err
    code, _, err = run(["data", "inspect", str(tmp_path / "nothing-here")], capsys)
    assert code == 2 and "no such file" in err


def test_data_without_action_prints_help(capsys):
    code, out, _ = run(["data"], capsys)
    assert code == 2 and "inspect" in out


def test_cli_and_data_imports_stay_light():
    code = ("import sys, gabril_bench.cli.main as m, gabril_bench.data, gabril_bench.cli.data; m.build_parser(); "
            "heavy = [x for x in ('torch', 'cv2', 'ale_py', 'gymnasium') if x in sys.modules]; "
            "print(heavy); sys.exit(1 if heavy else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
