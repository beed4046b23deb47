"""Attention maps beside human gaze (the paper's Fig. 7): ``gabril-bench explain CELL_OR_CHECKPOINT``.

For ``N`` frames of the cell's demonstration data (held-out validation samples first, frames whose human
gaze is valid) or of an evaluation rollout of the policy, one PNG per frame shows side by side:

1. the observation (the current frame, with the action digit where the task is confounded),
2. the human gaze mask (demonstrations only: rollouts have no human gaze),
3. the method's attention map: :meth:`Method.attention` ``(B, h, w)``, rescaled to the frame size
   (bicubic) and Gaussian-smoothed (``sigma`` pixels), as the paper builds its maps,
4. the same for BC (``--compare``, else the store's BC cell of the same task and seed).

Alignment with human gaze per method, per frame and averaged (``summary.json``, ``summary.md``):

* ``pearson``: Pearson correlation of the attention map and the gaze mask over pixels;
* ``kl_gaze_attention``: KL(gaze || attention), both normalised to sum to 1 (eps 1e-8); lower is better.

Checkpoints are ``<cell>/policy.pt`` = ``{"state_dict", "spec"}`` (written by ``runner.cell``). The method is
rebuilt from the spec; a method that needs a pretrained gaze predictor or VQ-VAE gets it from the store's
artefacts (nothing is trained here: a missing artefact is an error saying which one and how to make it).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError

# The attention-vs-gaze measures live in gaze.alignment (the validation metrics use them without this module).
from ..gaze.alignment import DEFAULT_SIGMA, EPS, alignment, smooth_attention  # noqa: F401

# Rebuilding a cell's method from its policy.pt (with its artefacts) lives in runner.restore, which never
# imports this module back; the names stay importable from here.
from ..runner.cell_context import resolve_cell  # noqa: F401
from ..runner.restore import restore_policy as load_policy
from ..training.checkpoint import LoadedPolicy, read_checkpoint  # noqa: F401

if TYPE_CHECKING:
    pass



# ------------------------------------------------------------------------------------------ loading
def resolve_checkpoint(ref: str, store_root: str | Path | None) -> Path:
    """A checkpoint file, a cell folder, or a cell key (with ``store_root``) -> the ``policy.pt`` path."""
    p = Path(ref)
    if p.is_file():
        return p
    if p.is_dir() and (p / "policy.pt").is_file():
        return p / "policy.pt"
    if store_root is not None:
        from ..runner.store import ResultStore

        store = ResultStore(store_root)
        candidates = [k for k in store.keys() if k == ref] or [k for k in store.keys() if k.startswith(ref)]
        if len(candidates) > 1:
            raise ConfigError(f"cell prefix {ref!r} is ambiguous in {store_root}: {', '.join(candidates[:5])}")
        if candidates:
            path = store.cell_dir(candidates[0]) / "policy.pt"
            if path.is_file():
                return path
            raise ConfigError(f"cell {candidates[0]} has no policy.pt yet (state: {store.state(candidates[0])}); "
                              f"finish it with `gabril-bench run-cell {store_root} {candidates[0]}`")
    raise ConfigError(f"{ref!r} is neither a checkpoint file, a cell folder, nor a cell key"
                      + (f" of store {store_root}" if store_root else " (pass --store STORE to look up keys)"))


def find_bc_cell(store_root: str | Path, spec: dict) -> Path | None:
    """The store's BC checkpoint of the same task (same seed preferred)."""
    from ..runner.store import ResultStore

    store = ResultStore(store_root)
    best = None
    for key in store.keys():
        try:
            s = store.read_spec(key)
        except ValueError:  # a damaged cell (DamagedCellError): not a candidate
            continue
        if s.get("method") != "bc" or s.get("task") != spec.get("task"):
            continue
        path = store.cell_dir(key) / "policy.pt"
        if not path.is_file():
            continue
        if s.get("seed") == spec.get("seed"):
            return path
        best = best or path
    return best


# ------------------------------------------------------------------------------------------ frames
def demo_frames(spec: dict, bundle, n: int) -> tuple[np.ndarray, np.ndarray | None, list[int]]:
    """(obs uint8 (N,k,H,W), gaze masks float (N,H,W), sample ids): held-out samples with valid gaze first.

    ``bundle``: the cell's :class:`~gabril_bench.training.context.ResolvedCell` (its task info and demos)."""
    import torch

    from ..training.data import build_training_data

    data = build_training_data(bundle.demo(), bundle.info, seed=int(spec["seed"]), gaze_fraction=1.0)
    current = data.stack_index[:, -1].numpy()
    has_gaze = np.asarray(data.frame_gaze_valid)[current]
    pools = [data.val_idx.numpy(), data.train_idx.numpy()]
    chosen: list[int] = []
    for pool in pools:
        pool = np.sort(pool[has_gaze[pool]])
        if pool.size == 0:
            continue
        take = min(n - len(chosen), pool.size)
        chosen += [int(i) for i in pool[np.linspace(0, pool.size - 1, take).round().astype(int)]]
        if len(chosen) >= n:
            break
    if not chosen:
        raise ConfigError(f"task {spec['task']}: no demonstration frame has valid human gaze")
    idx = torch.as_tensor(sorted(set(chosen)))
    obs = data.obs_uint8(idx).numpy()
    masks = data.gaze_masks(idx, current_only=True)[:, 0].numpy().astype(np.float32)
    return obs, masks, idx.tolist()


def rollout_frames(spec: dict, policy: LoadedPolicy, n: int, device: str = "cpu", every: int = 5
                   ) -> tuple[np.ndarray, None, list[int]]:
    """Observations of a greedy evaluation rollout (Atari), one every ``every`` steps."""
    from .. import registry
    from ..envs.atari import make_atari_env
    from ..training.engine import policy_fn

    tspec = registry.tasks.get(spec["task"])
    if tspec.domain != "atari":
        raise ConfigError("--source rollout is available for Atari tasks; use --source demo for driving")
    info = policy.method.info
    env = make_atari_env(tspec.options["game"], frame_stack=info.obs_shape[0],
                         confounded=tspec.options.get("variant") == "confounded",
                         max_episode_steps=int(spec.get("eval", {}).get("max_steps", 5000)))
    act = policy_fn(policy.method, __import__("torch").device(device))
    obs, _ = env.reset(seed=int(spec["seed"]))
    frames, steps, t = [], [], 0
    while len(frames) < n and t < n * every * 20:
        if t % every == 0:
            frames.append(np.asarray(obs))
            steps.append(t)
        obs, _, term, trunc, _ = env.step(int(np.asarray(act(np.asarray(obs)[None]))[0]))
        t += 1
        if term or trunc:
            obs, _ = env.reset()
    env.close()
    return np.stack(frames), None, steps


# ------------------------------------------------------------------------------------------ maps
def attention_maps(policy: LoadedPolicy, obs: np.ndarray, sigma: float = 2.0, device: str = "cpu"
                   ) -> np.ndarray | None:
    """Attention ``(N,H,W)`` in [0,1]: ``Method.attention``, bicubic to the frame size, Gaussian-smoothed."""
    import torch

    x = torch.from_numpy(np.ascontiguousarray(obs)).to(device).float().div_(255.0)
    with torch.inference_mode():
        att = policy.method.attention(x)
    if att is None:
        return None
    return smooth_attention(att, tuple(obs.shape[-2:]), sigma)


# ------------------------------------------------------------------------------------------ output
def _render_frame(obs: np.ndarray, gaze: np.ndarray | None, maps: list[tuple[str, np.ndarray | None]],
                  title: str) -> bytes:
    """One figure (observation, human gaze, each method's attention) as PNG bytes."""
    import io

    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    frame = obs[-1]
    panels = [("observation", None)] + ([("human gaze", gaze)] if gaze is not None else []) + maps
    fig, axes = plt.subplots(1, len(panels), figsize=(2.6 * len(panels), 2.9))
    axes = np.atleast_1d(axes)
    for ax, (name, overlay) in zip(axes, panels):
        ax.imshow(frame, cmap="gray", vmin=0, vmax=255)
        if overlay is not None:
            ax.imshow(overlay, cmap="jet", alpha=0.5, vmin=0, vmax=1)
        elif name != "observation":
            ax.text(0.5, 0.5, "no attention map", transform=ax.transAxes, ha="center", color="w")
        ax.set_title(name, fontsize=8)
        ax.axis("off")
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=120, format="png")
    plt.close(fig)
    return buf.getvalue()


def explain(ref: str, *, out_dir: str | Path, frames: int = 8, store_root: str | Path | None = None,
            compare: str | None = None, source: str = "demo", sigma: float = 2.0, device: str = "cpu"
            ) -> dict[str, Any]:
    """Render the attention figures and the alignment summary; returns the summary dict.

    Nothing is written until every figure is rendered: a failure (a refused checkpoint, a missing store)
    leaves ``out_dir`` as it was, not created when it did not exist.
    """
    from ..atomic import atomic_write_bytes

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out {out_dir} is a file; pass a folder for the frames and summaries")
    path = resolve_checkpoint(ref, store_root)
    spec = read_checkpoint(path).spec
    if store_root is None and path.parent.parent.name == "cells":
        store_root = path.parent.parent.parent
    bundle = resolve_cell(spec)
    bundle.demo()  # loaded first, as the policies and the frames share it
    policy = load_policy(path, store_root, device, demo_from=bundle)
    policies = [policy]
    notes = list(policy.notes)
    bc_path = None
    if compare:
        bc_path = resolve_checkpoint(compare, store_root)
    elif spec["method"] != "bc" and store_root is not None:
        bc_path = find_bc_cell(store_root, spec)
        if bc_path is None:
            notes.append(f"no BC cell of task {spec['task']} in {store_root}: BC column left out (pass --compare)")
    if bc_path is not None:
        bc_spec = read_checkpoint(bc_path).spec
        same = bc_spec["task"] == spec["task"] and bc_spec.get("data") == spec.get("data")
        bc = load_policy(bc_path, store_root, device, demo_from=bundle if same else None)
        bc.label = "BC" if bc_spec["method"] == "bc" else bc.label
        if bc.label == policy.label:
            bc.label += " (compare)"
        policies.append(bc)
        notes += bc.notes
    if source == "demo":
        obs, gaze, ids = demo_frames(spec, bundle, frames)
    elif source == "rollout":
        obs, gaze, ids = rollout_frames(spec, policy, frames, device)
    else:
        raise ConfigError(f"unknown --source {source!r}; use demo or rollout")
    maps = {p.label: attention_maps(p, obs, sigma, device) for p in policies}
    per_frame = []
    files: dict[str, bytes] = {}
    for i, fid in enumerate(ids):
        entry: dict[str, Any] = {"frame": int(fid)}
        if gaze is not None:
            for label, m in maps.items():
                if m is not None:
                    entry[label] = alignment(m[i], gaze[i])
        per_frame.append(entry)
        title = f"{spec['task']} / seed {spec['seed']} / {'sample' if source == 'demo' else 'step'} {fid}"
        files[f"frame_{i:03d}.png"] = _render_frame(
            obs[i], None if gaze is None else gaze[i],
            [(f"{label} attention", m[i] if m is not None else None) for label, m in maps.items()], title)
    summary: dict[str, Any] = {
        "checkpoint": str(path), "task": spec["task"], "seed": spec["seed"], "source": source, "frames": len(ids),
        "sigma": sigma, "methods": {}, "notes": notes,
        "metrics": {"pearson": "Pearson correlation of the smoothed attention map and the human gaze mask "
                               "(higher = more aligned)",
                    "kl_gaze_attention": "KL(gaze || attention), both normalised to sum 1 (lower = more aligned)"},
    }
    for p in policies:
        m = maps[p.label]
        row: dict[str, Any] = {"checkpoint": str(p.path), "method": p.spec["method"], "params": p.spec["params"],
                               "has_attention": m is not None}
        if m is not None and gaze is not None:
            vals = [f[p.label] for f in per_frame if p.label in f]
            for key in ("pearson", "kl_gaze_attention"):
                arr = np.array([v[key] for v in vals], float)
                row[key] = float(np.nanmean(arr)) if np.isfinite(arr).any() else None
        elif m is None:
            notes.append(f"{p.label}: the method returns no attention map (Method.attention is None)")
        summary["methods"][p.label] = row
    summary["per_frame"] = per_frame
    files["summary.json"] = (json.dumps(summary, indent=2, default=str) + "\n").encode()
    files["summary.md"] = render_summary_md(summary).encode()
    out_dir.mkdir(parents=True, exist_ok=True)  # only now: every figure is rendered
    for name, data in files.items():
        atomic_write_bytes(out_dir / name, data)
    return summary


def render_summary_md(summary: dict[str, Any]) -> str:
    lines = [f"# Attention vs human gaze: {summary['task']} (seed {summary['seed']})", "",
             f"- frames: {summary['frames']} from the {'demonstrations' if summary['source'] == 'demo' else 'rollout'}"
             f"; attention: Method.attention rescaled bicubic to the frame, Gaussian sigma {summary['sigma']} px",
             *(f"- {k}: {v}" for k, v in summary["metrics"].items()), "",
             "| method | Pearson (mean over frames) | KL(gaze‖attention) |", "|---|:-:|:-:|"]
    for label, row in summary["methods"].items():
        fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
        lines.append(f"| {label} | {fmt(row.get('pearson'))} | {fmt(row.get('kl_gaze_attention'))} |")
    if summary["notes"]:
        lines += ["", *(f"- note: {n}" for n in summary["notes"])]
    return "\n".join(lines) + "\n"
