"""A stored cell's ``policy.pt`` rebuilt: its method (with the store's pretrained artefacts), a batched policy,
or its held-out metrics.

The checkpoint's spec is resolved by :func:`~gabril_bench.runner.cell_context.resolve_cell`, as the run
resolved it, and the training code receives that context (:mod:`gabril_bench.training.checkpoint`,
:mod:`gabril_bench.training.heldout`). Used by the CARLA agent adapter, ``gabril-bench explain`` and tools.
Nothing is trained here: a missing artefact is an error naming it and how to make it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError
from ..training.checkpoint import Checkpoint, LoadedPolicy, load_weights, read_checkpoint, restore_method
from ..training.context import ResolvedCell
from .cell_context import resolve_cell
from .store import ResultStore

if TYPE_CHECKING:
    from ..method import Artefacts


def store_of(path: Path) -> Path | None:
    """The store a ``<store>/cells/<key>/policy.pt`` lies in (None for a checkpoint elsewhere)."""
    return path.parent.parent.parent if path.parent.parent.name == "cells" else None


def checkpoint_cell(ckpt: Checkpoint, path: str | Path, store_root: str | Path | None = None) -> ResolvedCell:
    """The resolved cell of a checkpoint read from ``path``, with the artefacts of ``store_root`` (default: the
    store the checkpoint lies in, if any)."""
    root = store_root if store_root is not None else store_of(Path(path))
    return resolve_cell(ckpt.spec, artefacts_dir=ResultStore(root).artefacts_dir if root is not None else None)


def load_artefacts(cell: ResolvedCell, *, device: Any = "cpu") -> Artefacts:
    """The pretrained artefacts the cell's method declares, from its store's ``artefacts/``; never trains."""
    from ..method import Artefacts

    out = Artefacts()
    needs = cell.needs
    if not (needs.gaze_predictor or needs.vqvae):
        return out
    name = cell.spec.method
    try:
        from ..pretrain.artefacts import GAZE_PREDICTOR, VQVAE, artefact_identity, artefact_key, load_model
    except ImportError:
        raise ConfigError(f"method {name} needs a pretrained gaze predictor/VQ-VAE, and this build has "
                          "no gabril_bench.pretrain to load it with") from None
    if cell.artefacts_dir is None:
        raise ConfigError(f"method {name} needs its pretrained artefacts: pass --store STORE (the store "
                          "the cell ran in, whose artefacts/ folder holds them)")
    folder = cell.artefacts_dir
    for kind, wanted in ((GAZE_PREDICTOR, needs.gaze_predictor), (VQVAE, needs.vqvae)):
        if not wanted:
            continue
        # with the cell's budget overrides, as it was trained
        fields = artefact_identity(kind, task=cell.task, demo=cell.demo(), info=cell.info,
                                   budget=cell.budget, request=cell.request)
        path = folder / kind / artefact_key(fields) / "model.pt"
        if not path.is_file():
            raise ConfigError(f"method {name} needs the {kind} artefact {path.parent.name}, which is not in "
                              f"{folder}/{kind}/. Rerun the cell in this store "
                              f"(`gabril-bench run-cell {folder.parent} {cell.key}`) to build it, or copy the "
                              "artefacts/ folder from the machine that trained it.")
        model = load_model(path, device)
        if kind == GAZE_PREDICTOR:
            out.gaze_predictor = model
        else:
            out.vqvae = model
    return out


def restore_policy(path: str | Path, store_root: str | Path | None = None, device: str = "cpu",
                   demo_from: ResolvedCell | None = None) -> LoadedPolicy:
    """Rebuild the method of a ``policy.pt`` from its spec (with its store's artefacts) and load its weights.

    ``demo_from``: a resolved cell of the same task and data (the caller's own, or another checkpoint's)
    whose task and demonstrations are used instead of loading them again. Weights that do not fit the
    method are kept out and named in the result's ``notes``.
    """
    path = Path(path)
    ckpt = read_checkpoint(path)
    cell = checkpoint_cell(ckpt, path, store_root)
    if demo_from is not None:
        cell.share_data(demo_from)
    return restore_method(cell, ckpt, path, artefacts=load_artefacts(cell, device=device), device=device)


def load_method(path: str | Path, *, store_root: str | Path | None = None, device: str = "cpu"):
    """Rebuild the method saved in ``path`` (``{"state_dict", "spec"}``) and load its weights (all must fit)."""
    path = Path(path)
    ckpt = read_checkpoint(path)
    needs = ckpt.method_cls.requirements_for(ckpt.params)
    if needs.gaze_predictor or needs.vqvae:
        # Artefact-dependent methods need the task's data to find their artefacts.
        return restore_policy(path, store_root=store_root, device=device).method
    cell = checkpoint_cell(ckpt, path, store_root)
    method = ckpt.method_cls(ckpt.params, cell.info)
    load_weights(method, path, ckpt.state_dict)
    return method.to(device).eval()


def load_policy(path: str | Path, *, store_root: str | Path | None = None, device: str = "cpu"):
    """A numpy policy ``uint8 (B, k, H, W) -> actions`` for the checkpoint at ``path``."""
    from ..training.engine import policy_fn

    method = load_method(path, store_root=store_root, device=device)
    return policy_fn(method, checkpoint_path=str(path))


def heldout_metrics(checkpoint: str | Path, *, store_root: str | Path | None = None, device: str = "cpu",
                    batch_size: int | None = None) -> dict[str, float]:
    """Recompute the validation metrics of a saved ``policy.pt`` on the held-out samples of its cell.

    The cell's data, split (its training seed) and gaze fraction are rebuilt from the checkpoint's spec,
    the method (with its pretrained artefacts from ``store_root``, found from the path when it lies in a
    store) is loaded, and the validation runs as after the last epoch; ``val_acc`` equals the logged
    final ``val_acc`` of the cell.
    """
    from ..training.heldout import restored_heldout_metrics

    path = Path(checkpoint)
    cell = checkpoint_cell(read_checkpoint(path), path, store_root)
    data = cell.training_data()
    loaded = restore_policy(path, store_root, device, demo_from=cell)
    if loaded.notes:
        raise ConfigError(f"{path}: the weights do not fit method {cell.spec.method} ({'; '.join(loaded.notes)}); "
                          "was the method changed since the cell ran? Rerun the cell with --force")
    return restored_heldout_metrics(cell, loaded.method, data, device=device, batch_size=batch_size)
