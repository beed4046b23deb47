"""`gabril-bench list` is compact by default (task families, reasons once); `show method` in text and JSON."""

import json

from gabril_bench import registry
from gabril_bench.cli.main import main


def test_list_is_compact_with_families_and_reasons_once(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    n_tasks = len(registry.tasks.all())
    assert len(out.splitlines()) < 60 < n_tasks
    assert "atari confounded " in out and "driving carla seen" in out and "Alien-confounded-v0 ... UpNDown-confounded-v0" in out
    assert out.count("CARLA server not configured") == 1
    assert "by family: bc 1" in out and "presets: reg, paper-carla, official-atari, official-carla" in out
    assert main(["list", "--all"]) == 0
    full = capsys.readouterr().out
    assert all(s.name in full for s in registry.tasks.all())
    assert full.count("CARLA server not configured") == 1


def test_list_methods_json_has_parameters_and_presets(capsys):
    assert main(["list", "methods", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert "lam" in rows["gabril"]["parameters"] and "official-carla" in rows["gabril"]["presets"]


def test_show_method_text_and_json(capsys):
    assert main(["show", "method", "gabril"]) == 0
    out = capsys.readouterr().out
    assert "distribution:  gabril-bench" in out and "requirements:  gaze@train" in out
    lam = next(line for line in out.splitlines() if line.strip().startswith("lam "))
    assert lam.split()[:3] == ["lam", "float", "10.0"] and lam.split()[-1] == "10.0"  # driving default: official
    assert "paper-carla: lam=0.0001" in out  # the paper's stated CARLA lambda, as a preset
    assert "official-carla: lam=10.0" in out
    assert main(["show", "method", "GMD", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["name"] == "gmd" and info["requirements"]["gaze_predictor"] is True
    assert {"igmd", "corrected"} <= set(info["presets"]) and info["distribution_version"]
    by_name = {p["name"]: p for p in info["parameters"]}
    assert by_name["dropout_prob"] == {"name": "dropout_prob", "type": "float", "default": 0.7, "domains": {}}
    assert main(["show", "method", "nope"]) == 2
    assert "unknown method 'nope'" in capsys.readouterr().err
