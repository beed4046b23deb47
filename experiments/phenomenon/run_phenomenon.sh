#!/usr/bin/env bash
# The phenomenon study of docs/phenomenon.md and the quick-budget table of docs/budgets.md, at the quick
# budget, on two local workers: BC on five games' normal variant, BC and GABRIL (human-mask target, as when the
# study was made; lambda 10 and 100) on three
# games' confounded variant, three training seeds each (42 cells, about an hour on 2 cores).
#   bash experiments/phenomenon/run_phenomenon.sh [STORE]
set -euo pipefail
STORE="${1:-results/phenomenon}"
gabril-bench run --methods bc --tasks MsPacman-normal-v0,Qbert-normal-v0,DemonAttack-normal-v0,Breakout-normal-v0,Seaquest-normal-v0 \
  --seeds 0-2 --budget quick --store "$STORE" -j 2 --no-report
gabril-bench run --methods bc --tasks MsPacman-confounded-v0,Qbert-confounded-v0,DemonAttack-confounded-v0 \
  --seeds 0-2 --budget quick --store "$STORE" -j 2 --no-report
gabril-bench run --methods "gabril[target=reg,lam=10,100]" --tasks MsPacman-confounded-v0,Qbert-confounded-v0,DemonAttack-confounded-v0 \
  --seeds 0-2 --budget quick --store "$STORE" -j 2 --no-report
