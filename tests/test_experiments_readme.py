"""experiments/README.md has an entry for every study under experiments/ and names no study that is gone."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "experiments"


def test_every_study_has_an_entry_and_every_entry_a_study():
    studies = {p.relative_to(EXPERIMENTS).as_posix() for p in EXPERIMENTS.rglob("*")
               if p.suffix in (".py", ".sh") and "__pycache__" not in p.parts}
    text = (EXPERIMENTS / "README.md").read_text(encoding="utf-8")
    named = set(re.findall(r"experiments/([\w/]+\.(?:py|sh))", text))
    assert studies, "no study found under experiments/"
    assert studies <= named, f"studies without a command in experiments/README.md: {sorted(studies - named)}"
    assert named <= studies, f"experiments/README.md names studies that do not exist: {sorted(named - studies)}"
