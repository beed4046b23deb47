from __future__ import annotations

from pathlib import Path

from gabril_bench.data.roots import ENV_VAR, data_root


def test_explicit_wins(monkeypatch, tmp_path):
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "env"))
    assert data_root(tmp_path / "x") == tmp_path / "x"


def test_env_then_default(monkeypatch, tmp_path):
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "env"))
    assert data_root(None) == tmp_path / "env"
    monkeypatch.setenv(ENV_VAR, "")
    assert data_root(None) == Path.home() / ".cache" / "gabril-bench" / "data"
    monkeypatch.delenv(ENV_VAR)
    assert data_root() == Path.home() / ".cache" / "gabril-bench" / "data"
    assert data_root("~/d") == Path.home() / "d"
