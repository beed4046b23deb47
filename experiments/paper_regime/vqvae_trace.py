"""A VQ-VAE trained exactly as a cell's artefact is, with its loss split into its terms at every update.

Runs the pretraining code itself (``gabril_bench.pretrain.vqvae.train_vqvae`` on the artefact builder's data
slice and seed, at a budget's schedule; ``--lr`` overrides the rate), with its loss wrapped so that every
``--every`` updates, and at every update whose loss exceeds ``--loud``, it prints the reconstruction term
(MSE / Var(training frames)), the quantiser term (q_latent + 0.25 e_latent) and the largest encoder output.
At the schedule's own rate the final losses equal those in the artefact's ``status.json``. A VQ-VAE whose
quantiser term grows with the encoder's output has diverged, whatever its reconstruction.

    python experiments/paper_regime/vqvae_trace.py --task Assault-confounded-v0 --budget paper-cpu [--lr 1e-4]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import torch
import torch.nn.functional as F

from gabril_bench.pretrain import vqvae
from gabril_bench.pretrain.artefacts import _slice_data
from gabril_bench.pretrain.identity import PRETRAIN_SEED, VQVAE, fit_config
from gabril_bench.runner.cell_context import resolve_cell
from gabril_bench.runner.grid import expand_grid
from gabril_bench.training.engine import seed_everything


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--budget", default="paper-cpu")
    parser.add_argument("--lr", type=float, default=None, help="learning rate (default: the schedule's)")
    parser.add_argument("--every", type=int, default=25, help="print every N updates (25)")
    parser.add_argument("--loud", type=float, default=50.0, help="also print any update whose loss exceeds this")
    args = parser.parse_args()
    (cell,) = expand_grid(args.task, "oreo", "0", args.budget)
    resolved = resolve_cell({**cell.identity(), "key": cell.key})
    config = fit_config(VQVAE, "atari", resolved.budget)
    if args.lr is not None:
        config = replace(config, lr=args.lr)
    torch.set_num_threads(1)
    demo = resolved.demo()
    seed_everything(PRETRAIN_SEED)  # as the artefact builder: seeded, then the data slice, then training
    data = _slice_data(VQVAE, demo, resolved.info, demo.num_episodes)
    step, worst = 0, 0.0

    def traced_loss(model: vqvae.VQVAE, x: torch.Tensor, variance: float) -> torch.Tensor:
        """``vqvae.vqvae_loss``, the same operations in the same order, with its terms printed."""
        nonlocal step, worst
        z = model.encoder(x)
        q, quantiser, _ = model.quantizer(z)
        reconstruction = F.mse_loss(model.decoder(q), x) / variance
        loss = reconstruction + quantiser.mean()
        if not torch.is_grad_enabled():  # the held-out pass after training: not an update
            return loss
        step += 1
        value = float(loss.detach())
        worst = max(worst, value)
        if step % args.every == 0 or value > args.loud:
            print(f"update {step}: loss {value:.3f} = reconstruction {float(reconstruction.detach()):.3f} + "
                  f"quantiser {float(quantiser.mean().detach()):.3f}; max |z| {float(z.detach().abs().max()):.1f}")
        return loss

    print(f"{args.task} at {args.budget}: lr {config.lr:g}, batch {config.batch_size}, {config.epochs} epochs of "
          f"{len(data.train_idx)} frames")
    vqvae.vqvae_loss = traced_loss  # train_vqvae's loss, looked up at each call
    _, logs = vqvae.train_vqvae(data, config)
    print(f"frame variance {logs['data_variance']:.4f}; final epoch's mean loss {logs['train_loss']:.3f}; "
          f"held-out loss {logs['val_loss']:.3f}; largest loss of any update {worst:.1f} "
          "(a mean-frame reconstruction scores 1.0)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
