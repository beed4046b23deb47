"""Ray executor (``gabril-bench run --executor ray [--address HOST:PORT] [-j N]``).

One remote task per cell, each calling the same stateless :func:`run_cell` on the same store. Without
``--address`` a local Ray instance is started for the run (``-j`` caps its CPUs) and stopped after it;
with ``--address`` (or ``auto``, or ``RAY_ADDRESS``) the cells go to an existing cluster. Every node must
have gabril-bench (and the method plugins) installed and see the store path: a shared filesystem, or a
per-node store whose ``cells/`` folders are copied together afterwards (keys are content hashes, so
copying then ``collect`` merges them).

Resource requests per cell come from a table derived from the method's spec (:func:`default_resources`)
and can be overridden per method on the command line (``--resources 'oreo:num_cpus=2,num_gpus=1'``,
``'*:memory=4G'``). Requests larger than the whole cluster are clamped with a warning (Ray would queue
them forever). A cell whose worker crashed is retried by Ray ``max_retries`` times; either way the store
decides the final state, and rerunning the command picks up whatever did not finish.
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .executors import Executor, apply_env, cell_label, forwarded_env, store_states

GiB = 1024**3
RESOURCE_KEYS = ("num_cpus", "num_gpus", "memory")


def parse_size(text: str | float | int) -> float:
    """``'4G'``, ``'512M'``, ``'2.5GiB'`` or a byte count -> bytes."""
    if isinstance(text, (int, float)):
        return float(text)
    m = re.fullmatch(r"\s*([0-9.]+)\s*([kKmMgGtT]?)(i?[bB])?\s*", str(text))
    if not m:
        raise ConfigError(f"cannot parse memory size {text!r}; write e.g. 4G, 512M or a byte count")
    scale = {"": 1, "k": 1024, "m": 1024**2, "g": GiB, "t": 1024**4}[m.group(2).lower()]
    return float(m.group(1)) * scale


def parse_resource_overrides(items: Sequence[str] | None) -> dict[str, dict[str, float]]:
    """``['oreo:num_cpus=2,num_gpus=1', '*:memory=4G']`` -> ``{'oreo': {...}, '*': {...}}``."""
    out: dict[str, dict[str, float]] = {}
    for item in items or ():
        method, sep, body = item.partition(":")
        if not sep or not method.strip():
            raise ConfigError(f"--resources {item!r}: write METHOD:key=value[,key=value] (METHOD may be '*')")
        req: dict[str, float] = {}
        for part in filter(None, (p.strip() for p in body.split(","))):
            key, eq, value = part.partition("=")
            key = key.strip()
            if not eq or key not in RESOURCE_KEYS:
                raise ConfigError(f"--resources {item!r}: unknown entry {part!r}; keys are {', '.join(RESOURCE_KEYS)}")
            req[key] = parse_size(value) if key == "memory" else float(value)
        out.setdefault(method.strip().lower(), {}).update(req)
    return out


def default_resources(spec: dict[str, Any], cluster_gpus: float = 0.0) -> dict[str, float]:
    """Per-cell request derived from the method's declared needs (the table in docs/scale-out.md).

    * every cell: 1 CPU, 2 GiB;
    * a pretrained gaze predictor or VQ-VAE to build or load: 3 GiB (VQ-VAE methods, i.e. OREO: 2 CPUs, 4 GiB);
    * one GPU per cell when the cluster has GPUs (the whole uint8 dataset lives on the device).
    """
    from .. import registry

    req = {"num_cpus": 1.0, "num_gpus": 0.0, "memory": 2.0 * GiB}
    try:
        mspec = registry.methods.get(spec["method"])
        needs = mspec.requirements
        try:  # parameter-dependent needs (e.g. gabril[target=teacher] needs a gaze predictor)
            params = mspec.params.resolve(spec.get("params", {}))
            needs = mspec.load().requirements_for(params)
        except Exception:
            pass
    except Exception:
        return req
    if needs.gaze_predictor:
        req["memory"] = 3.0 * GiB
    if needs.vqvae:
        req.update(num_cpus=2.0, memory=4.0 * GiB)
    if cluster_gpus > 0:
        req["num_gpus"] = 1.0
    return req


def _ray_cell(store_root: str, key: str, env: dict[str, str], cwd: str | None,
              device: str | None) -> tuple[str, str, str, int]:
    """The remote task body (module-level so Ray ships it by reference)."""
    import socket

    apply_env(env)
    if cwd and os.path.isdir(cwd):
        os.chdir(cwd)  # relative data roots in specs resolve as they did for the launcher
    from .cell import run_cell

    state = run_cell(store_root, key, progress=False, device=device)
    return key, state, socket.gethostname(), os.getpid()


class RayExecutor(Executor):
    """One Ray task per cell."""

    name = "ray"

    def __init__(self, address: str | None = None, jobs: int | None = None,
                 resources: dict[str, dict[str, float]] | Sequence[str] | None = None, max_retries: int = 1,
                 device: str | None = None, init_kwargs: dict[str, Any] | None = None):
        self.address = address
        self.jobs = jobs
        if resources is None or isinstance(resources, dict):
            self.overrides = {k.lower(): dict(v) for k, v in (resources or {}).items()}
        else:
            self.overrides = parse_resource_overrides(resources)
        self.max_retries = max_retries
        self.device = device
        self.init_kwargs = dict(init_kwargs or {})
        self.hosts: dict[str, tuple[str, int]] = {}

    # --------------------------------------------------------------------------- resources
    def resources_for(self, spec: dict[str, Any], cluster: dict[str, float]) -> dict[str, float]:
        req = default_resources(spec, cluster.get("GPU", 0.0))
        req.update(self.overrides.get("*", {}))
        req.update(self.overrides.get(str(spec.get("method", "")).lower(), {}))
        return self._clamp(req, cluster, spec)

    @staticmethod
    def _clamp(req: dict[str, float], cluster: dict[str, float], spec: dict[str, Any]) -> dict[str, float]:
        names = {"num_cpus": "CPU", "num_gpus": "GPU", "memory": "memory"}
        out = dict(req)
        for key, rname in names.items():
            have = cluster.get(rname)
            if have is None or out.get(key, 0) <= have:
                continue
            print(f"ray: cell {spec.get('key')} ({spec.get('method')}) asks {key}={out[key]:g} but the whole cluster "
                  f"has {have:g}; asking for {have:g} instead (set --resources to change)", file=sys.stderr)
            out[key] = have
        if out.get("num_gpus", 0) <= 0:
            out.pop("num_gpus", None)
        return out

    # --------------------------------------------------------------------------------- run
    def _init(self):
        import ray

        if ray.is_initialized():
            return ray, False
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, **self.init_kwargs}
        address = self.address or os.environ.get("RAY_ADDRESS")
        if address:
            ray.init(address=address, **kwargs)
        else:
            if self.jobs:
                kwargs.setdefault("num_cpus", int(self.jobs))
            ray.init(**kwargs)
        return ray, True

    def run(self, store_root: Path, keys: Sequence[str], *, progress: bool = True) -> dict[str, str]:
        from .store import ResultStore

        keys = list(keys)
        if not keys:
            return {}
        try:
            ray, started = self._init()
        except ImportError:
            raise ConfigError("the ray executor needs Ray: pip install 'gabril-bench[distributed]' "
                              "(or pip install ray)") from None
        store_root = Path(store_root).resolve()
        store = ResultStore(store_root)
        try:
            cluster = {k: float(v) for k, v in ray.cluster_resources().items()}
            remote = ray.remote(_ray_cell)
            env = forwarded_env()
            cwd = os.getcwd()
            refs = {}
            for key in keys:
                opts = self.resources_for(store.read_spec(key), cluster)
                ref = remote.options(max_retries=self.max_retries, **opts).remote(
                    str(store_root), key, env, cwd, self.device)
                refs[ref] = key
            if progress:
                print(f"ray: {len(keys)} cells on a cluster with {cluster.get('CPU', 0):g} CPUs, "
                      f"{cluster.get('GPU', 0):g} GPUs", flush=True)
            pending = list(refs)
            t0 = time.time()
            n = 0
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    key = refs[ref]
                    n += 1
                    try:
                        _, state, host, pid = ray.get(ref)
                        self.hosts[key] = (host, pid)
                    except Exception as exc:  # worker crashed past its retries, or the task errored
                        state = "error"
                        if progress:
                            print(f"ray: cell {key}: {type(exc).__name__}: {exc}", flush=True)
                    if progress:
                        print(f"[{n}/{len(keys)}] {state:<7} {cell_label(store_root, key)} "
                              f"({time.time() - t0:.0f}s)", flush=True)
        finally:
            if started:
                ray.shutdown()
        return store_states(store_root, keys)
