"""Learning curves of BC on the synthetic data: held-out accuracy and evaluation return vs updates.

The measurements behind the CPU budgets (``docs/budgets.md``). For each game and training seed, trains
BC on the normal variant under one optimisation setting and, at each checkpoint (a number of updates),
records the held-out action accuracy and cross-entropy, the majority-action baseline, and the return of
the policy over evaluation episodes (the suite's protocol and evaluation seeds), with its action
statistics. A uniform-random policy is evaluated on the same seeds once per game.

    python experiments/learning_curves/learning_curves.py --games MsPacman,Breakout --seeds 0,1 --updates 2000 \
        --checkpoints 250,500,1000,2000 --batch 64 --precision bf16 --out lc.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import torch


def evaluate(policy, game: str, *, episodes: int, seed: int, max_steps: int, confounded: bool = False):
    from gabril_bench.envs.vector_eval import evaluate_atari

    eps = evaluate_atari(policy, game, episodes=episodes, seed=seed, max_episode_steps=max_steps,
                         confounded=confounded, progress=False)
    return [float(e.score) for e in eps], [e.extra for e in eps]


def random_policy(n_actions: int, seed: int):
    rng = np.random.default_rng(seed)

    def act(obs: np.ndarray) -> np.ndarray:
        return rng.integers(n_actions, size=len(obs))

    return act


@torch.inference_mode()
def validate(method, data, precision: str) -> dict[str, float]:
    from gabril_bench.training.engine import autocast_for

    method.eval()
    idx_all = data.val_idx
    correct, ce, n = 0, 0.0, 0
    for s in range(0, len(idx_all), 512):
        idx = idx_all[s:s + 512]
        x = data.obs_uint8(idx).float().div_(255.0).contiguous(memory_format=torch.channels_last)
        with autocast_for(torch.device("cpu"), precision):
            logits = method(x).float()
        y = data.actions[idx]
        ce += float(torch.nn.functional.cross_entropy(logits, y, reduction="sum"))
        correct += int((logits.argmax(1) == y).sum())
        n += len(idx)
    method.train()
    train_counts = torch.bincount(data.actions[data.train_idx], minlength=data.info.num_actions)
    majority = int(train_counts.argmax())
    return {"val_acc": correct / n, "val_ce": ce / n,
            "val_majority_acc": float((data.actions[idx_all] == majority).float().mean())}


def run_curve(game: str, seed: int, args, writer, fh) -> None:
    from gabril_bench_tasks.atari.synthetic.generate import ensure_synthetic_dataset

    from gabril_bench import registry
    from gabril_bench.data.gabril_atari import read_gabril_atari
    from gabril_bench.method import Artefacts, Batch
    from gabril_bench.training.data import build_training_data
    from gabril_bench.training.engine import gather_extras, optimisation_step, policy_fn, seed_everything

    tspec = registry.tasks.get(f"{game}-{args.variant}-v0")
    task = tspec.load()
    info = task.info()
    path = ensure_synthetic_dataset(game, episodes=args.data_episodes, max_steps=args.max_steps, progress=False)
    demo = read_gabril_atari(path, clip_gaze=True).first_episodes(args.episodes)
    data = build_training_data(demo, info, seed=seed)
    mspec = registry.methods.get(args.method)
    params = mspec.params.resolve(json.loads(args.params), domain="atari")
    seed_everything(seed)
    torch.manual_seed(seed)
    method = mspec.load()(params, info, Artefacts())
    method.to(memory_format=torch.channels_last)
    extras = method.prepare(data)
    opt = torch.optim.Adam([p for p in method.parameters() if p.requires_grad], lr=args.lr)
    total = args.updates
    if args.schedule == "cosine":
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda u: 0.5 * (1 + math.cos(math.pi * min(u, total) / total)))
    elif args.schedule.startswith("step"):  # stepN: halve every N updates
        every = int(args.schedule[4:])
        sched = torch.optim.lr_scheduler.StepLR(opt, step_size=every, gamma=0.5)
    else:
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda u: 1.0)
    gen = torch.Generator().manual_seed(seed)
    checkpoints = sorted(int(c) for c in args.checkpoints.split(","))
    updates, t_train, loss_sum, loss_n = 0, 0.0, 0.0, 0
    method.train()
    while updates < total:
        perm = data.train_idx[torch.randperm(len(data.train_idx), generator=gen)]
        for b in range(0, len(perm), args.batch):
            idx = perm[b:b + args.batch]
            t0 = time.perf_counter()
            batch = Batch(data, idx, data.obs_uint8(idx), gather_extras(extras, idx), True)
            out = optimisation_step(method, opt, batch, precision=args.precision)
            sched.step()
            t_train += time.perf_counter() - t0
            updates += 1
            loss_sum += float(out.loss.detach())
            loss_n += 1
            if updates in checkpoints:
                val = validate(method, data, args.precision)
                t1 = time.perf_counter()
                scores, extra = evaluate(policy_fn(method), game, episodes=args.eval_episodes, seed=seed,
                                         max_steps=args.eval_max_steps, confounded=args.variant == "confounded")
                t_eval = time.perf_counter() - t1
                method.train()
                top = np.mean([e.get("top_action_share", float("nan")) for e in extra])
                rep = np.mean([e.get("action_repeat_rate", float("nan")) for e in extra])
                row = {"game": game, "variant": args.variant, "method": args.method, "params": args.params,
                       "seed": seed, "episodes": args.episodes,
                       "frames": len(data.train_idx), "batch": args.batch, "lr": args.lr, "schedule": args.schedule,
                       "precision": args.precision, "updates": updates, "train_seconds": round(t_train, 1),
                       "eval_seconds": round(t_eval, 1), "train_loss": round(loss_sum / max(loss_n, 1), 4),
                       **{k: round(v, 4) for k, v in val.items()},
                       "eval_mean": round(float(np.mean(scores)), 2), "eval_scores": json.dumps(scores),
                       "top_action_share": round(float(top), 3), "repeat_rate": round(float(rep), 3)}
                loss_sum, loss_n = 0.0, 0
                writer.writerow(row)
                fh.flush()
                print(" ".join(f"{k}={v}" for k, v in row.items() if k not in ("eval_scores", "params")), flush=True)
            if updates >= total:
                break


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--games", required=True)
    p.add_argument("--seeds", default="0")
    p.add_argument("--variant", default="normal")
    p.add_argument("--method", default="bc")
    p.add_argument("--params", default="{}", help="method parameters as JSON")
    p.add_argument("--episodes", type=int, default=4, help="demonstration episodes trained on")
    p.add_argument("--data-episodes", type=int, default=None, help="episodes of the cached file (default --episodes)")
    p.add_argument("--max-steps", type=int, default=1000, help="agent steps per demonstration episode")
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--schedule", default="constant", help="constant | cosine | stepN")
    p.add_argument("--updates", type=int, default=2000)
    p.add_argument("--checkpoints", default="250,500,1000,2000")
    p.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    p.add_argument("--eval-episodes", type=int, default=8)
    p.add_argument("--eval-max-steps", type=int, default=1500)
    p.add_argument("--random", action="store_true", help="also evaluate a uniform-random policy per game")
    p.add_argument("--out", required=True)
    args = p.parse_args()
    args.data_episodes = args.data_episodes or args.episodes
    out = Path(args.out)
    new = not out.exists()
    with open(out, "a", newline="") as fh:
        fields = ["game", "variant", "method", "params", "seed", "episodes", "frames", "batch", "lr", "schedule",
                  "precision", "updates", "train_seconds", "eval_seconds", "train_loss", "val_acc", "val_ce",
                  "val_majority_acc", "eval_mean", "eval_scores", "top_action_share", "repeat_rate"]
        writer = csv.DictWriter(fh, fieldnames=fields)
        if new:
            writer.writeheader()
        for game in args.games.split(","):
            if args.random:
                from gabril_bench.envs.atari import num_actions

                for seed in [int(s) for s in args.seeds.split(",")]:
                    scores, extra = evaluate(random_policy(num_actions(game), seed), game,
                                             episodes=args.eval_episodes, seed=seed, max_steps=args.eval_max_steps,
                                             confounded=args.variant == "confounded")
                    writer.writerow({"game": game, "variant": args.variant, "method": "random", "params": "{}",
                                     "seed": seed, "updates": 0,
                                     "eval_mean": round(float(np.mean(scores)), 2), "eval_scores": json.dumps(scores)})
                    fh.flush()
                    print(f"game={game} random seed={seed} eval_mean={np.mean(scores):.1f}", flush=True)
            for seed in [int(s) for s in args.seeds.split(",")]:
                run_curve(game, seed, args, writer, fh)


if __name__ == "__main__":
    torch.set_num_threads(int(os.environ.get("LC_THREADS", torch.get_num_threads())))
    main()
