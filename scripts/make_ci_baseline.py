"""Rebuild the committed baseline of the regression-gate proof (``tests/fixtures/ci-gate-baseline.json``).

The proof tests (``tests/report/test_ci_gate.py``) run deliberately broken versions of two plugin methods
(:mod:`gabril_bench.testing.broken_methods`) through ``gabril-bench run`` and ``check`` against this
baseline, made from the honest versions on the ``ci`` suite at the ``ci`` budget, exactly as
``docs/ci-recipe.md`` tells a method author to make theirs. Rebuild it after a change that moves the numbers
(a new default, a new ``ci`` budget, a new generator), on a quiet machine:

    python scripts/make_ci_baseline.py
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

BASELINE = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "ci-gate-baseline.json"


def main() -> None:
    from gabril_bench.cli.main import main as cli
    from gabril_bench.testing.broken_methods import GATE_PLUGINS, register_gate_plugin

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--store", default=None, help="result store to run in (default: a scratch folder)")
    p.add_argument("--out", default=str(BASELINE))
    args = p.parse_args()
    store = args.store or tempfile.mkdtemp(prefix="gb-ci-baseline-")
    for name in GATE_PLUGINS:
        register_gate_plugin(name)
    code = cli(["run", "--tasks", "ci", "--methods", ",".join(GATE_PLUGINS), "--budget", "ci", "--seeds", "0-2",
                "--store", store, "--quiet", "--no-report"])
    if code:
        raise SystemExit(f"the baseline grid failed (exit {code}); see `gabril-bench status {store}`")
    raise SystemExit(cli(["check", "--write-baseline", args.out, "--store", store]))


if __name__ == "__main__":
    main()
