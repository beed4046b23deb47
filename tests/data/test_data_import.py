"""`gabril-bench data import / list / inspect ROOT` on archives built here in the published layouts.

GABRIL Atari and CARLA: a dataset.zip holding dataset/<Game>/num_episodes_<N>_fs4_human.pt or
dataset/bench2drive220/route_<id>/seed_<s>/ (written with torch.save directly, not our writers).
Atari-HEAD: meta_data.csv plus per-game <game>.zip files holding <game>/<trial>.tar.bz2 + .txt.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import pytest
import torch
from test_atari_head import make_trial
from test_gabril_atari import official_dict
from test_gabril_carla import write_official

from gabril_bench.cli.main import main
from gabril_bench.data.gabril_atari import find_gabril_atari

META_CSV = ("GameName,trial_id,subject_id,load_trial,highest_score,total_frame,total_game_play_time,total_episode,"
            "max_error,avg_error,low_sample_rate,frame_averaging,fps\nbreakout,100,RZ,0,10,8,1000,1,1,1,0,0,20\n")


def run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def zip_folder(folder: Path, zpath: Path, under: Path | None = None) -> Path:
    """Zip every file below ``folder`` with paths relative to ``under`` (default: folder's parent)."""
    base = under or folder.parent
    with zipfile.ZipFile(zpath, "w", zipfile.ZIP_DEFLATED) as zf:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(base).as_posix())
    return zpath


def atari_zip(tmp: Path, games=("Breakout", "Alien")) -> Path:
    src = tmp / "atari-src" / "dataset"
    for g in games:
        (src / g).mkdir(parents=True)
        torch.save(official_dict(), src / g / "num_episodes_3_fs4_human.pt")
    (src.parent / "README.txt").write_text("not data\n")
    return zip_folder(src.parent, tmp / "atari-dataset.zip", under=src.parent)


def carla_zip(tmp: Path, drop: str | None = None) -> Path:
    src = tmp / "carla-src" / "dataset" / "bench2drive220"
    for route in (24759, 3100):
        for seed in (200, 201):
            write_official(src, route, seed, 3, stats={"score_composed": 50.0 + seed - 200})
    if drop:
        (src / drop).unlink()
    return zip_folder(src.parent, tmp / "carla-dataset.zip", under=src.parent.parent)


def head_root(tmp: Path) -> Path:
    """An Atari-HEAD download: meta_data.csv and breakout.zip (breakout/<trial>.tar.bz2 + .txt)."""
    root = tmp / "atari-head-download"
    game = tmp / "head-src" / "breakout"
    game.mkdir(parents=True)
    make_trial(game, "100_RZ_1", [(1, 1, 3, [16, 21])] * 4 + [(2, 2, 0, [500, 21])] * 4)
    root.mkdir()
    (root / "meta_data.csv").write_text(META_CSV)
    zip_folder(game, root / "breakout.zip")
    return root


def installed_files(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()) if root.exists() else []


def test_import_atari_zip_then_inspect_list_and_twice(tmp_path, capsys):
    root = tmp_path / "root"
    code, out, _ = run(["data", "import", str(atari_zip(tmp_path)), "--data-root", str(root)], capsys)
    assert code == 0, out
    assert "installed gabril-atari Alien" in out and "installed gabril-atari Breakout" in out
    assert "3 episodes, 15 frames" in out and "ignored 1 other file(s)" in out and "README.txt" in out
    installed = find_gabril_atari(root / "gabril-atari", "Breakout")  # where the Atari task looks first
    assert installed is not None and installed.name == "num_episodes_3_fs4_human.pt"
    manifest = json.loads((installed.parent / "manifest.json").read_text())
    entry = manifest["files"][0]
    assert entry["file"] == "num_episodes_3_fs4_human.pt" and entry["size"] == installed.stat().st_size
    assert entry["sha256"] == hashlib.sha256(installed.read_bytes()).hexdigest()
    assert (entry["episodes"], entry["frames"]) == (3, 15) and manifest["episodes"] == 3
    assert not [p for p in (root / "gabril-atari").iterdir() if p.name.startswith(".")]  # no staging left

    before = {p: p.stat().st_mtime_ns for p in root.rglob("*")}
    code, out, _ = run(["data", "import", str(tmp_path / "atari-dataset.zip"), "--data-root", str(root)], capsys)
    assert code == 0 and "nothing to do" in out and out.count("already installed") == 2
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*")} == before

    code, out, _ = run(["data", "inspect", str(root), "--json"], capsys)
    info = json.loads(out)
    (ds,) = info["datasets"]
    assert code == 0 and ds["format"] == "gabril-atari" and [g["name"] for g in ds["groups"]] == ["Alien", "Breakout"]
    assert ds["totals"]["episodes"] == 6 and ds["totals"]["frames"] == 30 and ds["totals"]["returns"]["mean"] == 20
    code, out, _ = run(["data", "list", "--data-root", str(root)], capsys)
    assert code == 0 and "Breakout" in out and "imported" in out and "3 episodes, 15 frames" in out


def test_inspect_official_dataset_folder_and_its_parent(tmp_path, capsys):
    with zipfile.ZipFile(atari_zip(tmp_path)) as zf:
        zf.extractall(tmp_path / "GABRIL-Atari")
    for target in (tmp_path / "GABRIL-Atari", tmp_path / "GABRIL-Atari" / "dataset"):
        code, out, _ = run(["data", "inspect", str(target)], capsys)
        assert code == 0 and "gabril-atari" in out and "(2 games)" in out
        assert "Breakout" in out and "total" in out and "100.0%" in out
    code, out, _ = run(["data", "inspect", str(tmp_path / "GABRIL-Atari"), "--game", "alien", "--json"], capsys)
    assert code == 0 and json.loads(out)["game"] == "Alien" and json.loads(out)["episodes"] == 3
    code, _, err = run(["data", "inspect", str(tmp_path / "GABRIL-Atari"), "--game", "Pong"], capsys)
    assert code == 2 and "no game or route 'Pong'" in err and "Alien, Breakout" in err


def test_import_extracted_folder(tmp_path, capsys):
    src = tmp_path / "atari-src"
    atari_zip(tmp_path, games=("Qbert",))
    root = tmp_path / "root"
    code, out, _ = run(["data", "import", str(src), "--data-root", str(root)], capsys)
    assert code == 0 and "installed gabril-atari Qbert" in out
    assert (root / "gabril-atari" / "Qbert" / "manifest.json").is_file()


def test_truncated_zip_is_refused_and_nothing_written(tmp_path, capsys):
    z = atari_zip(tmp_path)
    cut = tmp_path / "cut.zip"
    cut.write_bytes(z.read_bytes()[: z.stat().st_size // 2])
    root = tmp_path / "root"
    code, out, err = run(["data", "import", str(cut), "--data-root", str(root)], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1 and "cut.zip" in err and "re-download" in err
    assert installed_files(root) == []


def test_corrupt_member_refuses_the_whole_import(tmp_path, capsys):
    """A valid zip whose Alien file is truncated: neither game is installed."""
    src = tmp_path / "src" / "dataset"
    for g in ("Alien", "Breakout"):
        (src / g).mkdir(parents=True)
        torch.save(official_dict(), src / g / "num_episodes_3_fs4_human.pt")
    alien = src / "Alien" / "num_episodes_3_fs4_human.pt"
    alien.write_bytes(alien.read_bytes()[:5000])
    z = zip_folder(src, tmp_path / "bad.zip")
    root = tmp_path / "root"
    code, out, err = run(["data", "import", str(z), "--data-root", str(root)], capsys)
    assert code == 2 and err.count("\n") == 1 and "Alien" in err and "truncated or corrupt" in err
    assert installed_files(root) == []


def test_corrupt_zip_member_crc(tmp_path, capsys):
    z = atari_zip(tmp_path, games=("Breakout",))
    raw = bytearray(z.read_bytes())
    with zipfile.ZipFile(z) as zf:
        info = zf.getinfo("dataset/Breakout/num_episodes_3_fs4_human.pt")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 10
    raw[start:start + 20] = bytes(20)  # damage the compressed payload, keep the directory intact
    z.write_bytes(bytes(raw))
    root = tmp_path / "root"
    code, _, err = run(["data", "import", str(z), "--data-root", str(root)], capsys)
    assert code == 2 and err.count("\n") == 1 and "re-download" in err
    assert installed_files(root) == []


def test_import_carla_zip_partial_and_complete(tmp_path, capsys):
    root = tmp_path / "root"
    bad = carla_zip(tmp_path, drop="route_3100/seed_201/gaze.pt")
    code, _, err = run(["data", "import", str(bad), "--data-root", str(root)], capsys)
    assert code == 2 and "route_3100/seed_201 lacks gaze.pt" in err and "partial" in err
    assert installed_files(root) == []
    import shutil

    shutil.rmtree(tmp_path / "carla-src")
    good = carla_zip(tmp_path)
    code, out, _ = run(["data", "import", str(good), "--data-root", str(root)], capsys)
    assert code == 0 and "installed gabril-carla route_24759" in out and "2 episodes, 6 frames" in out
    assert (root / "bench2drive220" / "route_3100" / "seed_201" / "gaze.pt").is_file()  # where the CARLA task looks
    code, out, _ = run(["data", "inspect", str(root), "--json"], capsys)
    (ds,) = json.loads(out)["datasets"]
    assert ds["format"] == "gabril-carla" and ds["totals"]["episodes"] == 4
    assert ds["groups"][0]["returns"]["mean"] == 50.5
    code, out, _ = run(["data", "import", str(good), "--data-root", str(root)], capsys)
    assert code == 0 and "nothing to do" in out


def test_atari_head_root_inspect_and_import(tmp_path, capsys):
    download = head_root(tmp_path)
    code, out, _ = run(["data", "inspect", str(download), "--json"], capsys)
    (ds,) = json.loads(out)["datasets"]
    (g,) = ds["groups"]
    assert code == 0 and ds["format"] == "atari-head" and g["name"] == "breakout"
    assert (g["episodes"], g["frames"]) == (2, 8) and g["gaze_coverage"] == 0.5 and g["returns"]["max"] == 8
    code, out, _ = run(["data", "inspect", str(download), "--game", "Breakout", "--json"], capsys)
    info = json.loads(out)  # read in full (frames decoded, frame skip 4)
    assert code == 0 and info["format"] == "atari-head" and info["episodes"] == 2 and info["frames"] == 2

    root = tmp_path / "root"
    code, out, _ = run(["data", "import", str(download / "breakout.zip"), str(download / "meta_data.csv"),
                        "--data-root", str(root)], capsys)
    assert code == 0 and "installed atari-head breakout" in out and "2 episodes, 8 frames" in out
    assert (root / "atari-head" / "meta_data.csv").read_text() == META_CSV
    code, out, _ = run(["data", "inspect", str(root)], capsys)
    assert code == 0 and "atari-head" in out and "breakout" in out
    code, out, _ = run(["data", "import", str(download), "--data-root", str(root)], capsys)  # the folder: same files
    assert code == 0 and "nothing to do" in out


def test_damaged_atari_head_archive_is_one_line(tmp_path, capsys):
    game = tmp_path / "dl" / "breakout"
    game.mkdir(parents=True)
    make_trial(game, "100_RZ_1", [(1, 1, 3, [16, 21])] * 8)
    arc = game / "100_RZ_1.tar.bz2"
    arc.write_bytes(b"not an archive at all" * 10)
    (tmp_path / "dl" / "meta_data.csv").write_text(META_CSV)
    code, out, err = run(["data", "inspect", str(tmp_path / "dl"), "--game", "breakout"], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1 and "100_RZ_1.tar.bz2" in err
    root = tmp_path / "root"
    code, _, err = run(["data", "import", str(tmp_path / "dl"), "--data-root", str(root)], capsys)
    assert code == 2 and err.count("\n") == 1 and "truncated or corrupt" in err
    assert installed_files(root) == []


def test_other_content_is_refused_unless_replace(tmp_path, capsys):
    root = tmp_path / "root"
    hand = root / "gabril-atari" / "Breakout"
    hand.mkdir(parents=True)
    torch.save(official_dict(lengths=(2, 2, 2)), hand / "num_episodes_3_fs4_human.pt")
    z = atari_zip(tmp_path, games=("Breakout",))
    code, out, _ = run(["data", "list", "--data-root", str(root)], capsys)
    assert code == 0 and "no manifest (placed by hand)" in out
    code, _, err = run(["data", "import", str(z), "--data-root", str(root)], capsys)
    assert code == 2 and "--replace" in err
    code, out, _ = run(["data", "import", str(z), "--data-root", str(root), "--replace"], capsys)
    assert code == 0 and "installed gabril-atari Breakout" in out and (hand / "manifest.json").is_file()
    assert sorted(p.name for p in (root / "gabril-atari").iterdir()) == ["Breakout"]


@pytest.mark.parametrize("content", [b"", b"hello"])
def test_not_a_data_set(tmp_path, capsys, content):
    f = tmp_path / "x.zip"
    with zipfile.ZipFile(f, "w") as zf:
        zf.writestr("notes.md", content)
    code, _, err = run(["data", "import", str(f), "--data-root", str(tmp_path / "root")], capsys)
    assert code == 2 and "holds no GABRIL Atari" in err
    code, _, err = run(["data", "import", str(tmp_path / "missing.zip")], capsys)
    assert code == 2 and "no such file" in err


def test_import_single_game_and_route_folders(tmp_path, capsys):
    """A game folder or a route folder given alone is recognised by its own name."""
    atari_zip(tmp_path, games=("Freeway",))
    carla_zip(tmp_path)
    root = tmp_path / "root"
    code, out, _ = run(["data", "import", str(tmp_path / "atari-src" / "dataset" / "Freeway"),
                        str(tmp_path / "carla-src" / "dataset" / "bench2drive220" / "route_3100"),
                        "--data-root", str(root)], capsys)
    assert code == 0 and "installed gabril-atari Freeway" in out and "installed gabril-carla route_3100" in out
    assert "route_24759" not in out


def test_inspect_a_root_with_only_synthetic_data(tmp_path, capsys):
    (tmp_path / "synthetic" / "v2").mkdir(parents=True)
    code, _, err = run(["data", "inspect", str(tmp_path)], capsys)
    assert code == 2 and "only synthetic caches" in err and "data import" in err


def test_data_list_shows_synthetic_caches(tmp_path, capsys):
    game = tmp_path / "synthetic" / "v2" / "abc123" / "Breakout"
    game.mkdir(parents=True)
    (game / "num_episodes_6_fs4_human.pt").write_bytes(b"x" * 10)
    code, out, _ = run(["data", "list", "--data-root", str(tmp_path), "--json"], capsys)
    info = json.loads(out)
    assert code == 0 and info["real"] == []
    assert info["synthetic"][0]["games"] == {"Breakout": 6} and info["synthetic"][0]["version"] == "v2"
    code, out, _ = run(["data", "list", "--data-root", str(tmp_path)], capsys)
    assert "real data (0)" in out and "v2/abc123  Breakout (6 ep)" in out
