"""Held-out validation metrics of a saved ``policy.pt``, recomputed from the checkpoint alone.

Apart from :mod:`.validation` (which the engine runs every epoch) because it rebuilds a cell from its spec:
it needs the checkpoint loader and the runner's data request, which the engine must not import.
"""

from __future__ import annotations

from pathlib import Path

import torch


def heldout_metrics(checkpoint: str | Path, *, store_root: str | Path | None = None, device: str = "cpu",
                    batch_size: int | None = None) -> dict[str, float]:
    """Recompute the validation metrics of a saved ``policy.pt`` on the held-out samples of its cell.

    The cell's data, split (its training seed) and gaze fraction are rebuilt from the checkpoint's spec,
    the method (with its pretrained artefacts from ``store_root``, found from the path when it lies in a
    store) is loaded, and :func:`validate` runs as after the last epoch; ``val_acc`` equals the logged
    final ``val_acc`` of the cell.
    """
    from .. import registry
    from ..errors import ConfigError
    from ..runner.data_request import cell_budget, data_request_for
    from .checkpoint import read_checkpoint, restore_policy
    from .data import build_training_data
    from .precision import use_channels_last
    from .validation import VAL_BATCH, validate

    path = Path(checkpoint)
    spec = read_checkpoint(path).spec
    budget = cell_budget(spec)  # with the cell's overrides, as execute_cell resolves it
    tspec = registry.tasks.get(spec["task"])
    task = tspec.load(budget)
    info = task.info()
    request = data_request_for(tspec, budget, spec.get("data_root"))
    demo = task.load_demos(request, progress=False)
    data = build_training_data(demo, info, seed=int(spec["seed"]), gaze_fraction=request.gaze_fraction)
    loaded = restore_policy(path, store_root, device, demo_bundle=(tspec, task, info, request, demo))
    if loaded.notes:
        raise ConfigError(f"{path}: the weights do not fit method {spec['method']} ({'; '.join(loaded.notes)}); "
                          "was the method changed since the cell ran? Rerun the cell with --force")
    method, dev = loaded.method, torch.device(device)
    if use_channels_last(dev):  # the memory layout training used, so the arithmetic is the same
        method.to(memory_format=torch.channels_last)
    data.to(dev)
    extras = {k: v.to(dev) for k, v in method.prepare(data).items()}  # as training: e.g. predicted masks
    return validate(method, data, device=dev, precision=budget.precision, batch_size=batch_size or VAL_BATCH,
                    extras=extras)
