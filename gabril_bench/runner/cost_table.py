"""Shipped costs: what a plan is estimated from when this machine has measured nothing (``gabril-bench
calibrate`` measures; :mod:`.estimate` prefers those measurements).

Every training figure is one BC update (forward, loss, backward, Adam step) at batch 64 on **one** torch
thread, in seconds, by CPU kind (:mod:`.hardware`) and the precision the update really runs at. Where a
figure was not measured on that kind it is derived from measured ones, and the comment says how. Other
frame sizes scale with the pixel count (the convolutions dominate), and T threads divide the time by T.
"""

from __future__ import annotations

#: AVX2-only CPU (AMD EPYC, 2 vCPU), fp32, 84 x 84 Atari frames: measured 257 samples/s at batch 64 on one
#: thread (`scripts/bench_training.py --threads 1 --batch 64`, load average 0.4, 2026-12-24;
#: docs/results/2026-12-24-quickstart-avx2.md). bf16 runs fp32 on this kind (no native bf16 kernels).
AVX2_ATARI_FP32_UPDATE_SECONDS = 64 / 257

#: AVX512-BF16 EPYC, fp32, 84 x 84 Atari frames, batch 64, one thread (measured: see the table below).
AVX512_ATARI_FP32_UPDATE_SECONDS = 64 / 302

#: Seconds per BC update of 84 x 84 Atari frames, batch 64, one thread: kind -> precision used -> seconds.
ATARI_UPDATE_SECONDS: dict[str, dict[str, float]] = {
    "avx2": {"fp32": AVX2_ATARI_FP32_UPDATE_SECONDS},
    # AMD EPYC with AVX512-BF16, 2 vCPU: measured 302 samples/s fp32 and 699 bf16 at batch 64 on one thread
    # (the runner's own measurement at the start of a run, load average below 0.6, 2026-12-25;
    # docs/results/2026-12-25-avx512-bf16-costs.md).
    "avx512-bf16": {"fp32": AVX512_ATARI_FP32_UPDATE_SECONDS, "bf16": 64 / 699},
    # Intel Xeon with AMX-BF16, measured at batch 64 on one thread: 325 samples/s fp32, 779 bf16
    # (docs/budgets.md, "Precision").
    "amx": {"fp32": 64 / 325, "bf16": 64 / 779},
}
ATARI_REFERENCE_PIXELS = 84 * 84

#: Seconds per BC update of 45 x 80 driving frames, batch 64, one thread (the CPU budgets' size).
DRIVING_UPDATE_SECONDS: dict[str, dict[str, float]] = {
    # measured: 276 samples/s fp32 on the AVX2 EPYC (docs/driving.md, the driving-confounded suite)
    "avx2": {"fp32": 64 / 276},
    # measured: 900-980 samples/s bf16 on the AVX512-BF16 EPYC (same section); fp32 derived from the
    # Atari figure by the AVX2 machine's driving/Atari ratio (0.232 / 0.249)
    "avx512-bf16": {"fp32": AVX512_ATARI_FP32_UPDATE_SECONDS * (64 / 276) / AVX2_ATARI_FP32_UPDATE_SECONDS,
                    "bf16": 64 / 940},
    # derived: the Atari figures times the driving/Atari ratios above (not measured on this kind)
    "amx": {"fp32": 64 / 325 * (64 / 276) / AVX2_ATARI_FP32_UPDATE_SECONDS, "bf16": 64 / 779 * (64 / 940) / (64 / 699)},
}
DRIVING_REFERENCE_PIXELS = 45 * 80

#: Seconds per evaluation step of the protocol's Atari environment (4 emulated frames, no policy), one core.
#: Measured: 1251 steps/s on the Xeon, 1215 on the AVX512-BF16 EPYC (docs/performance.md, "Evaluation", the
#: no-policy in-process limit). The AVX2 EPYC's is assumed equal to the other EPYC's (the emulator uses no
#: vector units); provisional like its training figure.
ATARI_STEP_SECONDS: dict[str, float] = {"avx2": 1 / 1215, "avx512-bf16": 1 / 1215, "amx": 1 / 1251}

#: Embedded driving evaluation: the slow end of the simulator's measured 25-60 rendered steps/s
#: (docs/driving.md, "Measured").
DRIVING_STEPS_PER_SECOND = 25.0


def update_seconds(kind: str, domain: str, precision_used: str, pixels: int, threads: int = 1) -> float:
    """Shipped seconds of one BC update at batch 64 for frames of ``pixels`` pixels on ``threads`` threads."""
    table, ref = ((ATARI_UPDATE_SECONDS, ATARI_REFERENCE_PIXELS) if domain == "atari"
                  else (DRIVING_UPDATE_SECONDS, DRIVING_REFERENCE_PIXELS))
    row = table.get(kind, table["avx2"])
    seconds = row.get(precision_used, row["fp32"])
    return seconds * pixels / ref / max(1, threads)


def atari_step_seconds(kind: str) -> float:
    """Shipped seconds per Atari evaluation step on CPU kind ``kind``."""
    return ATARI_STEP_SECONDS.get(kind, ATARI_STEP_SECONDS["avx2"])


#: A whole cell of each built-in method (training and evaluation, not the gaze predictor's or VQ-VAE's
#: pretraining) relative to BC's cell at the same budget: domain -> method -> factor. Measured at the
#: ``paper-cpu`` budget cut to 8 epochs, fp32, one seed of MsPacman confounded, 2 cells side by side on a
#: 2-core AVX512-BF16 EPYC (docs/results/2026-12-25-avx512-bf16-costs.md). A method not listed (a plugin's)
#: is counted as BC until a cell of it finishes on the machine. Keys are method settings
#: (:func:`.estimate.method_setting`): a setting not listed takes its method's factor.
METHOD_CELL_FACTORS: dict[str, dict[str, float]] = {"atari": {
    "bc": 1.0, "visarl": 1.14, "agil": 1.95, "contrastive": 3.22, "cgl": 0.92, "gril": 1.0,
    "gabril": 1.01, "gabril[target=reg]": 1.09, "gmd": 1.11, "gmd+gabril": 1.23, "oreo": 1.33, "oreo+gabril": 1.27,
}}


#: A pretraining update of each artefact kind, per sample, relative to the BC update's per-sample cost on the
#: same frames (fp32). Measured at the ``paper-cpu`` budget on MsPacman confounded (predictor: 712 updates
#: of batch 64 in 261 s; VQ-VAE: 534 in 210 s; both side by side on a 2-core AVX512-BF16 EPYC, against the
#: BC update's 0.212 s per 64 samples; docs/results/2026-12-25-avx512-bf16-costs.md). Driving assumes the
#: Atari figures.
PRETRAIN_SAMPLE_FACTORS: dict[str, float] = {"gaze_predictor": 1.73, "vqvae": 1.86}
