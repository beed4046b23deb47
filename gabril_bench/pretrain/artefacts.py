"""Build, cache and share the pretrained artefacts (gaze predictor, VQ-VAE) of a data slice.

Official practice (docs/fidelity.md#shared-seed-1-artefacts): each artefact is trained once with seed 1 and shared by every
policy seed that trains on the same data. Here an artefact's identity is

* ``kind`` and a code version;
* the task: domain, game, variant (``confounded`` included), frame stack, observation shape;
* the data: ``task.data_identity(request)`` without the slice fields, plus the number of episodes it
  trains on. The **gaze predictor** trains on the first ``round(n * gaze_fraction)`` episodes (the
  official checkpoint path is ``..._ep_<n*gaze_ratio>_...``), all with gaze; the **VQ-VAE** on all
  ``n`` episodes (it uses no gaze). So cells whose slices give the same episodes share one artefact;
* the resolved pretraining schedule (epochs, lr, batch, StepLR, update cap, split, seed) and, for the
  predictor, the gaze-mask parameters.

Schedules under a budget: epochs = ``budget.predictor_epochs`` / ``budget.vqvae_epochs`` for Atari and
half of that for driving (official: 1000 Atari, 500 driving); the StepLR period is scaled by the same
factor as the epochs; the batch size is the official one (1024 Atari, 128 driving) unless the budget sets
``batch_size`` (the smoke budget does); ``pretrain_max_updates_per_epoch`` caps updates per epoch.

Layout: ``<store>/artefacts/<kind>/<key>/`` with ``model.pt`` (config + state_dict, written
atomically), ``spec.json`` (identity + provenance) and ``status.json`` (training | done | failed,
timings, losses, heartbeat; the predictor's final held-out ``val_kl`` / ``val_cc``), and for the gaze
predictor ``validation.csv``, its held-out validation per epoch (:mod:`.heldout`). ``lock`` (created
with O_EXCL) is present while one worker trains it: a
second worker waits, polling the status, and loads the result when it is done (it never reads a
half-written model: ``model.pt`` is replaced atomically and the status turns ``done`` only after it).
A lock whose local owner process is dead, or whose status heartbeat is older than ``stale_after_s``,
is broken; if the first builder failed, the next waiter tries once itself.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import socket
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ..errors import ConfigError
from ..method import Artefacts
from ..registry import MethodRequirements
from ..training.budgets import Budget
from .heldout import CURVE_FILE
from .identity import (  # noqa: F401  (the identity's names, for the modules that import them from here)
    ARTEFACT_VERSION,
    BUDGET_EPOCH_SCALE,
    GAZE_PREDICTOR,
    PAPER_EPOCHS,
    PRETRAIN_SEED,
    VAL_RATIO,
    VQVAE,
    FitConfig,
    artefact_identity,
    artefact_key,
    fit_config,
    training_episodes,
)

STATE_TRAINING = "training"
STATE_DONE = "done"
STATE_FAILED = "failed"


# -------------------------------------------------------------------------------------- model files
def _model_from_config(kind: str, config: dict[str, Any]) -> nn.Module:
    if kind == GAZE_PREDICTOR:
        from .predictor import GazePredictor

        return GazePredictor(config["in_channels"], domain=config["domain"], out_channels=config["out_channels"],
                             frame=_frame(config))
    from .vqvae import VQVAE as VQVAEModel

    return VQVAEModel(config["in_channels"], domain=config["domain"], num_embeddings=config["num_embeddings"],
                      frame=_frame(config))


def _frame(config: dict[str, Any]) -> tuple[int, int] | None:
    frame = config.get("frame")
    return (int(frame[0]), int(frame[1])) if frame else None


def save_model(path: Path, kind: str, model: nn.Module) -> None:
    from ..atomic import atomic_write_bytes

    buf = io.BytesIO()
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    torch.save({"kind": kind, "config": model.config(), "state_dict": state}, buf)
    atomic_write_bytes(path, buf.getvalue())


def load_model(path: Path, device: torch.device | str = "cpu") -> nn.Module:
    """The artefact saved at ``path``; an unsafe or damaged file is one ``CheckpointError`` line."""
    from ..training.torch_file import CheckpointError, load_torch_file

    blob = load_torch_file(path, "pretrained artefact")
    if not isinstance(blob, dict) or blob.get("kind") not in (GAZE_PREDICTOR, VQVAE) or not isinstance(
            blob.get("config"), dict) or not isinstance(blob.get("state_dict"), dict):
        raise CheckpointError(f"{path}: pretrained artefact refused as damaged: expected a dict with 'kind', "
                              "'config' and 'state_dict'; delete its folder and rerun the cell to rebuild it")
    try:
        model = _model_from_config(blob["kind"], blob["config"])
        model.load_state_dict(blob["state_dict"])
    except (TypeError, ValueError, KeyError, RuntimeError):  # a config or weights that fit no model
        raise CheckpointError(f"{path}: pretrained artefact refused as damaged: its config or weights fit no "
                              f"{blob['kind']} model; delete its folder and rerun the cell to rebuild it") from None
    model.requires_grad_(False)
    return model.to(device).eval()


# ------------------------------------------------------------------------------------------ locking
def _read_json(path: Path) -> dict[str, Any]:
    try:
        with open(path) as fh:
            return json.load(fh)
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def _try_lock(path: Path) -> bool:
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as fh:
        json.dump({"host": socket.gethostname(), "pid": os.getpid(), "time": time.time()}, fh)
    return True


def _lock_stale(directory: Path, stale_after_s: float) -> bool:
    lock = directory / "lock"
    try:
        mtime = lock.stat().st_mtime
    except FileNotFoundError:
        return False
    owner = _read_json(lock)
    if owner.get("host") == socket.gethostname() and "pid" in owner:
        from ..atomic import pid_alive

        return not pid_alive(int(owner["pid"]))
    # Another machine (or an unreadable lock): trust the owner's heartbeat in status.json.
    beat = float(_read_json(directory / "status.json").get("updated", 0.0))
    return time.time() - max(beat, mtime) > stale_after_s


def _break_lock(directory: Path) -> None:
    lock = directory / "lock"
    # Move it aside first so that two waiters breaking the same stale lock cannot delete a fresh one.
    aside = directory / f".lock.stale.{socket.gethostname()}.{os.getpid()}"
    try:
        os.replace(lock, aside)
        aside.unlink()
    except FileNotFoundError:
        pass


def _write_status(directory: Path, **fields: Any) -> dict[str, Any]:
    from ..atomic import atomic_write_json

    status = {**_read_json(directory / "status.json"), **fields, "updated": time.time()}
    atomic_write_json(directory / "status.json", status)
    return status


def get_or_build(directory: Path, kind: str, fields: dict[str, Any],
                 build: Callable[[Callable[[int, float], None]], tuple[nn.Module, dict[str, Any]]], *,
                 device: torch.device | str = "cpu", poll_s: float = 5.0, stale_after_s: float = 1800.0,
                 provenance: dict[str, Any] | None = None) -> tuple[nn.Module, dict[str, Any]]:
    """Load the artefact in ``directory`` if done; otherwise build it under the lock (or wait for the owner).

    ``build(heartbeat)`` trains the model, calling ``heartbeat(epoch, loss)`` per epoch; it returns the
    model and its logs. Returns ``(model, status)``.
    """
    from ..atomic import atomic_write_json, clean_temp_files

    directory = Path(directory)
    model_path = directory / "model.pt"
    while True:
        status = _read_json(directory / "status.json")
        if status.get("state") == STATE_DONE and model_path.exists():
            return load_model(model_path, device), status
        if _try_lock(directory / "lock"):
            try:
                status = _read_json(directory / "status.json")
                if status.get("state") == STATE_DONE and model_path.exists():  # finished while we looked
                    return load_model(model_path, device), status
                clean_temp_files(directory, ours_dead=True)  # litter of a builder killed mid-write
                started = time.time()
                atomic_write_json(directory / "spec.json", {**fields, "key": directory.name,
                                                            "provenance": provenance or {}})
                _write_status(directory, state=STATE_TRAINING, started=started, host=socket.gethostname(),
                              pid=os.getpid(), attempts=int(status.get("attempts", 0)) + 1, error=None,
                              device=str(device))

                def heartbeat(epoch: int, loss: float) -> None:
                    _write_status(directory, epoch=epoch, epochs=fields.get("fit", {}).get("epochs"), loss=loss)

                try:
                    model, logs = build(heartbeat)
                    save_model(model_path, kind, model)
                except BaseException as exc:
                    _write_status(directory, state=STATE_FAILED, finished=time.time(),
                                  seconds=time.time() - started, error=f"{type(exc).__name__}: {exc}")
                    raise
                status = _write_status(directory, state=STATE_DONE, finished=time.time(),
                                       seconds=time.time() - started, **logs)
                clean_temp_files(directory, ours_dead=True)
                return model, status
            finally:
                try:
                    (directory / "lock").unlink()
                except FileNotFoundError:
                    pass
        if not (directory / "lock").exists():  # released between our two looks: check again
            continue
        if _lock_stale(directory, stale_after_s):
            _break_lock(directory)
            continue
        time.sleep(poll_s)


# ------------------------------------------------------------------------------------------- builds
def _slice_data(kind: str, demo: Any, info: Any, episodes: int):
    from ..training.data import build_training_data

    part = demo.first_episodes(episodes) if episodes < demo.num_episodes else demo
    # randomness 0: the official predictor and VQ-VAE scripts load their data with --randomness 0.0
    pinfo = replace(info, val_ratio=VAL_RATIO[kind][info.domain], confound_randomness=0.0)
    # gaze_fraction=1: the predictor's episodes all keep their gaze (the official predictor data).
    return build_training_data(part, pinfo, seed=PRETRAIN_SEED, gaze_fraction=1.0)


def _builder(kind: str, demo: Any, info: Any, episodes: int, config: FitConfig, device: torch.device,
             progress: bool, curve_path: Path | None = None,
             ) -> Callable[[Callable[[int, float], None]], tuple[nn.Module, dict[str, Any]]]:
    def build(heartbeat: Callable[[int, float], None]) -> tuple[nn.Module, dict[str, Any]]:
        from ..training.engine import seed_everything

        seed_everything(PRETRAIN_SEED)
        data = _slice_data(kind, demo, info, episodes)
        if kind == GAZE_PREDICTOR:
            from .predictor import train_gaze_predictor

            return train_gaze_predictor(data, config, device=device, progress=progress, on_epoch=heartbeat,
                                        curve_path=curve_path)
        from .vqvae import train_vqvae

        return train_vqvae(data, config, device=device, progress=progress, on_epoch=heartbeat)

    return build


def build_artefacts(needs: MethodRequirements, *, task: Any, demo: Any, info: Any, budget: Budget,
                    request: Any, store: Any, device: torch.device | str | None = None, progress: bool = True,
                    poll_s: float = 5.0, stale_after_s: float = 1800.0) -> Artefacts:
    """The artefacts ``needs`` declares, trained once per identity and cached under ``store.artefacts_dir``."""
    device = torch.device(device) if device is not None else torch.device("cpu")
    out = Artefacts()
    kinds = [k for k, wanted in ((GAZE_PREDICTOR, needs.gaze_predictor), (VQVAE, needs.vqvae)) if wanted]
    for kind in kinds:
        if info.domain not in PAPER_EPOCHS:
            raise ConfigError(f"no pretraining recipe for domain {info.domain!r}; known: {sorted(PAPER_EPOCHS)}")
        fields = artefact_identity(kind, task=task, demo=demo, info=info, budget=budget,
                                   request=request)
        key = artefact_key(fields)
        directory = Path(store.artefacts_dir) / kind / key
        config = fit_config(kind, info.domain, budget)
        provenance = {"task": info.name, "budget": budget.name,
                      "policy_num_episodes": demo.num_episodes, "gaze_fraction": float(request.gaze_fraction),
                      "data_source": demo.meta.get("source"), "torch": torch.__version__}
        model, status = get_or_build(directory, kind, fields,
                                     _builder(kind, demo, info, fields["episodes"], config, device, progress,
                                              curve_path=directory / CURVE_FILE if kind == GAZE_PREDICTOR else None),
                                     device=device, poll_s=poll_s, stale_after_s=stale_after_s,
                                     provenance=provenance)
        if kind == GAZE_PREDICTOR:
            out.gaze_predictor = model
        else:
            out.vqvae = model
        out.extra[kind] = {"key": key, "path": str(directory), "status": status.get("state"),
                           "epochs": config.epochs}
        if kind == GAZE_PREDICTOR:  # its held-out quality (absent for predictors trained before it was measured)
            curve = directory / CURVE_FILE
            out.extra[kind].update(val_kl=status.get("val_kl"), val_cc=status.get("val_cc"),
                                   curve=str(curve) if curve.is_file() else None)
        else:  # its held-out loss, by which the report tells a diverged VQ-VAE (pretrain/quality.py)
            out.extra[kind].update(val_loss=status.get("val_loss"))
    return out


_TINY_CACHE: dict[tuple, nn.Module] = {}


def _demo_digest(demo: Any) -> str:
    h = hashlib.sha256()
    for arr in (demo.frames, demo.actions, demo.gaze_xy, demo.gaze_valid, demo.lengths):
        h.update(memoryview(np.ascontiguousarray(arr)).cast("B"))
    return h.hexdigest()


def build_tiny_artefacts(needs: MethodRequirements, *, info: Any, demo: Any, seed: int = 0,
                         updates: int = 2) -> Artefacts:
    """In-memory artefacts for the conformance kit: ``updates`` optimisation steps on the tiny demo.

    The predictor's output bias starts at the mean target, so that two updates leave a mask with
    contrast instead of one clamped flat to 0 (the default init's output is about -0.25). Results are
    cached per (kind, task info, demo content, seed) within the process and handed out as copies.
    """
    import copy

    out = Artefacts()
    config = FitConfig(epochs=1, lr=1e-3, batch_size=16, lr_step_epochs=0, max_updates_per_epoch=updates,
                       seed=seed)
    for kind, wanted in ((GAZE_PREDICTOR, needs.gaze_predictor), (VQVAE, needs.vqvae)):
        if not wanted:
            continue
        key = (kind, repr(info), _demo_digest(demo), seed, updates)
        if key not in _TINY_CACHE:
            data = _slice_data(kind, demo, info, demo.num_episodes)
            if kind == GAZE_PREDICTOR:
                from .predictor import train_gaze_predictor

                start = float(data.gaze_masks(data.train_idx[:256]).mean())
                _TINY_CACHE[key], _ = train_gaze_predictor(data, config, output_bias=start)
            else:
                from .vqvae import train_vqvae

                _TINY_CACHE[key], _ = train_vqvae(data, config)
        model = copy.deepcopy(_TINY_CACHE[key])
        if kind == GAZE_PREDICTOR:
            out.gaze_predictor = model
        else:
            out.vqvae = model
    return out
