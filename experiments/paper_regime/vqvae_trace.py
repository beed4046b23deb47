"""A VQ-VAE trained as a cell would train it, with its loss split into its terms at every update.

Trains the VQ-VAE of one Atari task at a budget's pretraining schedule (the same data slice, seed,
initialisation and Adam settings as ``gabril_bench.pretrain``; ``--lr`` overrides the rate) and prints, every
``--every`` updates and at every update whose loss exceeds ``--loud``, the reconstruction term
(MSE / Var(training frames)), the quantiser term (q_latent + 0.25 e_latent) and the largest encoder output.
A VQ-VAE whose quantiser term grows with the encoder's output has diverged, whatever its reconstruction.

    python experiments/paper_regime/vqvae_trace.py --task Assault-confounded-v0 --budget paper-cpu [--lr 1e-4]
"""

from __future__ import annotations

import argparse

import torch
import torch.nn.functional as F

from gabril_bench.pretrain.artefacts import _slice_data
from gabril_bench.pretrain.identity import PRETRAIN_SEED, VQVAE, fit_config
from gabril_bench.pretrain.vqvae import VQVAE as VQVAEModel
from gabril_bench.pretrain.vqvae import data_variance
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
    lr = args.lr or config.lr
    torch.set_num_threads(1)
    seed_everything(PRETRAIN_SEED)
    demo = resolved.demo()
    data = _slice_data(VQVAE, demo, resolved.info, demo.num_episodes)
    torch.manual_seed(config.seed)
    model = VQVAEModel(data.stack, domain="atari").to(memory_format=torch.channels_last)
    variance = data_variance(data, data.train_idx)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    print(f"{args.task} at {args.budget}: frame variance {variance:.4f}; lr {lr:g}, batch {config.batch_size}, "
          f"{config.epochs} epochs of {len(data.train_idx)} frames")
    shuffle = torch.Generator().manual_seed(config.seed)
    step, worst = 0, 0.0
    for epoch in range(config.epochs):
        order = data.train_idx[torch.randperm(len(data.train_idx), generator=shuffle)]
        for start in range(0, len(order), config.batch_size):
            x = data.obs_uint8(order[start:start + config.batch_size]).float().div_(255)
            x = x.contiguous(memory_format=torch.channels_last)
            z = model.encoder(x)
            q, quantiser, _ = model.quantizer(z)
            reconstruction = F.mse_loss(model.decoder(q), x) / variance
            loss = reconstruction + quantiser.mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            step += 1
            worst = max(worst, float(loss.detach()))
            if step % args.every == 0 or float(loss.detach()) > args.loud:
                print(f"epoch {epoch + 1} update {step}: loss {float(loss.detach()):.3f} = reconstruction "
                      f"{float(reconstruction.detach()):.3f} + quantiser {float(quantiser.mean().detach()):.3f}; "
                      f"max |z| {float(z.detach().abs().max()):.1f}")
    print(f"largest loss of any update: {worst:.1f} (a mean-frame reconstruction scores 1.0)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
