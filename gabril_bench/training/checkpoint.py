"""A cell's ``policy.pt`` read back, and its method rebuilt for the cell's resolved context.

:func:`read_checkpoint` checks the file and names its method; :func:`restore_method` builds the method for a
:class:`~gabril_bench.training.context.ResolvedCell` (made by the runner, with the pretrained artefacts it
loaded) and loads the weights. Loading a checkpoint from its path, with the store's artefacts, is
:mod:`gabril_bench.runner.restore`. Nothing here imports the runner, the pretraining or the report package.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..method import Artefacts
    from .context import ResolvedCell


@dataclass
class Checkpoint:
    """A ``policy.pt`` read back: its weights, its cell spec, and the method class and parameters it names."""

    state_dict: dict
    spec: dict
    method_cls: type
    params: Any


WHAT = "policy checkpoint"


def read_checkpoint(path: str | Path) -> Checkpoint:
    """Read ``path`` (``{"state_dict", "spec"}``, weights-only) and resolve its method; nothing is built yet.

    Raises:
        CheckpointError: one line when the file is unsafe (it asks to run code), damaged, or not a
            gabril-bench checkpoint (its spec lacks the method, params, task or seed).
    """
    import torch

    from .. import registry
    from .torch_file import CheckpointError, load_torch_file

    blob = load_torch_file(path, WHAT)
    damaged = f"{path}: {WHAT} refused as damaged: "
    if not isinstance(blob, dict) or not isinstance(blob.get("state_dict"), dict) or not isinstance(
            blob.get("spec"), dict):
        raise CheckpointError(damaged + "it is not a gabril-bench checkpoint (expected a dict with 'state_dict' "
                              "and 'spec', as a cell's policy.pt holds)")
    spec, weights = blob["spec"], blob["state_dict"]
    if not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in weights.items()):
        raise CheckpointError(damaged + "its state_dict holds entries that are not named tensors")
    for key, kind in (("method", str), ("task", str), ("params", dict), ("seed", int)):
        if not isinstance(spec.get(key), kind) or isinstance(spec.get(key), bool):
            raise CheckpointError(damaged + f"its spec has no valid {key!r} (a {kind.__name__})")
    mspec = registry.methods.get(spec["method"])
    registry.tasks.get(spec["task"])  # an unknown task: one line now, not a KeyError later
    return Checkpoint(weights, spec, mspec.load(), mspec.params.resolve(spec["params"]))


def load_weights(method: Any, path: str | Path, state_dict: dict, *, strict: bool = True) -> tuple[list, list]:
    """``method.load_state_dict``; weights of the wrong shape are one :class:`CheckpointError` line."""
    from .torch_file import CheckpointError

    try:
        result = method.load_state_dict(state_dict, strict=strict)
    except RuntimeError as exc:  # torch lists every mismatch on its own line: name the first
        lines = [ln.strip() for ln in str(exc).splitlines()[1:] if ln.strip()] or [str(exc).strip()]
        raise CheckpointError(f"{path}: {WHAT} refused as damaged: its weights do not fit method "
                              f"{type(method).__name__} ({lines[0][:160]})") from None
    return (list(result.missing_keys), list(result.unexpected_keys)) if result is not None else ([], [])


@dataclass
class LoadedPolicy:
    method: Any
    spec: dict[str, Any]
    path: Path
    label: str
    notes: list[str] = field(default_factory=list)


def restore_method(cell: ResolvedCell, ckpt: Checkpoint, path: str | Path, *, artefacts: Artefacts | None = None,
                   device: str = "cpu") -> LoadedPolicy:
    """The method of checkpoint ``ckpt`` (read from ``path``) built for its resolved ``cell`` with ``artefacts``,
    its weights loaded; weights that do not fit are kept out and named in the result's ``notes``."""
    from ..method import Artefacts

    method = ckpt.method_cls(ckpt.params, cell.info, artefacts if artefacts is not None else Artefacts())
    notes = []
    missing, unexpected = load_weights(method, path, ckpt.state_dict, strict=False)
    if missing or unexpected:
        notes.append(f"state dict mismatch: missing {list(missing)[:5]}, unexpected {list(unexpected)[:5]}")
    method.to(device).eval()
    text = cell.spec.label or ""  # "<task> / <method[params]> / seed <n>": the middle names the policy
    label = text.split(" / ")[1] if " / " in text else cell.spec.method
    return LoadedPolicy(method, ckpt.spec, Path(path), label, notes)
