# gabril-bench regression gate for a method plugin (docs/ci-recipe.md).
# Copy to .github/workflows/gabril-bench.yml in your plugin's repository; replace `mymethod` with your
# method's registered name and pin GABRIL_BENCH to the suite version your baseline was made with.
name: gabril-bench regression gate
on:
  push:
  pull_request:
  workflow_dispatch:
    inputs:
      baseline:
        description: "write a new baseline (uploaded as an artifact) instead of checking"
        type: boolean
        default: false
env:
  GABRIL_BENCH: "gabril-bench"   # a version pin, a wheel URL or git+https://... of the suite
  METHOD: mymethod
jobs:
  gate:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with: {python-version: "3.11"}
      - name: install (CPU build of torch, the suite, your plugin)
        run: |
          pip install "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu
          pip install "$GABRIL_BENCH"
          pip install -e .
      - name: the ci grid (shipped data, ci budget, one torch thread per cell)
        run: |
          gabril-bench run --tasks ci --methods "bc,$METHOD" --budget ci --store results/ci -j 2 \
            --quiet --no-report
      - name: regression check
        if: ${{ !inputs.baseline }}
        run: gabril-bench check --against ci/baseline.json --store results/ci --methods "$METHOD"
      - name: write a baseline
        if: ${{ inputs.baseline }}
        run: gabril-bench check --write-baseline ci/baseline.json --store results/ci
      - uses: actions/upload-artifact@v4
        if: ${{ always() }}
        with:
          name: gabril-bench-results
          path: |
            results/ci
            ci/baseline.json
