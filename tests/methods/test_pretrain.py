"""Pretrained artefacts: predictor and VQ-VAE pieces, the artefact cache, its identity and its lock."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import replace
from types import SimpleNamespace

import pytest
import torch

from gabril_bench.pretrain import artefacts as art
from gabril_bench.pretrain.predictor import GazePredictor, predict_masks
from gabril_bench.pretrain.vqvae import VQVAE, VectorQuantizer, vqvae_loss
from gabril_bench.registry import MethodRequirements
from gabril_bench.training.budgets import Budget

TINY_BUDGET = Budget("tiny", epochs=1, max_updates_per_epoch=1, eval_episodes=1, eval_max_steps=10, batch_size=8,
                     predictor_epochs=1, vqvae_epochs=1, pretrain_max_updates_per_epoch=1)


def test_predictor_shapes_and_clamped_masks(tiny_atari):
    _, _, data = tiny_atari
    torch.manual_seed(0)
    p = GazePredictor(1)
    with torch.no_grad():
        p.decoder.up[-1].bias.fill_(0.5)
    masks = predict_masks(p, data)
    assert masks.dtype == torch.float16 and masks.shape == (data.num_samples, 1, 84, 84)
    assert float(masks.min()) >= 0.0 and float(masks.max()) <= 1.0
    with torch.no_grad():
        raw = p.raw(data.obs_uint8(torch.arange(3)).float() / 255)
    torch.testing.assert_close(masks[:3].float(), raw.clamp(0, 1), atol=1e-3, rtol=0)


def test_vector_quantizer_nearest_code_straight_through_and_loss():
    vq = VectorQuantizer(num_embeddings=3, embedding_dim=2)
    assert VectorQuantizer().embedding.weight.abs().max() <= 1 / 512
    with torch.no_grad():
        vq.embedding.weight.copy_(torch.tensor([[0.0, 0.0], [1.0, 1.0], [-2.0, 0.0]]))
    z = torch.tensor([[0.9, -1.5], [0.8, 1.0]]).reshape(1, 2, 1, 2).requires_grad_(True)  # (B, C, h, w)
    # positions: (0.9, 0.8) -> code 1; (-1.5, 1.0) -> code 2 (dist 1.25) rather than 0 (3.25)
    q, loss, idx = vq(z)
    assert idx.tolist() == [[1, 2]]
    torch.testing.assert_close(q.detach(), torch.tensor([[1.0, -2.0], [1.0, 0.0]]).reshape(1, 2, 1, 2))
    mse = ((q.detach() - z.detach()) ** 2).mean()
    torch.testing.assert_close(loss, (mse + 0.25 * mse).view(1))
    q.sum().backward()
    assert torch.equal(z.grad, torch.ones_like(z))  # straight-through


def test_vqvae_loss_normalises_reconstruction_by_data_variance():
    torch.manual_seed(0)
    m = VQVAE(1)
    x = torch.rand(2, 1, 84, 84)
    x_hat, vq, _ = m(x)
    torch.testing.assert_close(vqvae_loss(m, x, 0.5), ((x_hat - x) ** 2).mean() / 0.5 + vq.mean())


# ----------------------------------------------------------------------------------------- artefacts
class FakeTask:
    def __init__(self, ident, scope=("Tiny", "normal")):
        self.ident = ident
        self.scope = scope

    def artefact_scope(self):
        return self.scope

    def data_identity(self, request):
        return {**self.ident, "num_episodes": request.num_episodes, "gaze_fraction": request.gaze_fraction}


def _ctx(tiny_atari, gaze_fraction=1.0, episodes=None, confounded=False):
    info, demo, _ = tiny_atari
    if episodes is not None:
        demo = demo.first_episodes(episodes)
    info = replace(info, confounded=confounded)
    tspec = SimpleNamespace(name="tiny-v0", options={"game": "Tiny", "variant": "confounded" if confounded else "normal"})
    request = SimpleNamespace(gaze_fraction=gaze_fraction, num_episodes=demo.num_episodes)
    task = FakeTask({"source": "synthetic"}, scope=(tspec.options["game"], tspec.options["variant"]))
    return dict(task=task, demo=demo, info=info, budget=TINY_BUDGET, request=request)


def test_identity_follows_the_official_checkpoint_paths(tiny_atari):
    key = lambda kind, **kw: art.artefact_key(art.artefact_identity(kind, **_ctx(tiny_atari, **kw)))  # noqa: E731
    gp, vq = art.GAZE_PREDICTOR, art.VQVAE
    # predictor: episodes n * gaze_fraction (3 * 1/3 = 1 episode, the same as 1 episode with all gaze)
    assert key(gp, gaze_fraction=1 / 3) == key(gp, episodes=1)
    assert key(gp, gaze_fraction=1 / 3) != key(gp)
    # VQ-VAE: all n episodes, whatever the gaze fraction
    assert key(vq, gaze_fraction=1 / 3) == key(vq)
    assert key(vq, episodes=1) != key(vq)
    assert key(vq, confounded=True) != key(vq) and key(gp, confounded=True) != key(gp)
    assert key(gp) != key(vq)
    fields = art.artefact_identity(gp, **_ctx(tiny_atari))
    assert fields["fit"]["seed"] == 1 and fields["val_ratio"] == 0.95 and fields["fit"]["lr"] == 3e-4


def test_fit_config_per_domain_and_budget():
    paper = Budget("paper", epochs=500, max_updates_per_epoch=None, eval_episodes=100, eval_max_steps=5000)
    a = art.fit_config(art.GAZE_PREDICTOR, "atari", paper)
    assert (a.epochs, a.lr, a.batch_size, a.lr_step_epochs) == (1000, 3e-4, 1024, 0)
    d = art.fit_config(art.GAZE_PREDICTOR, "driving", paper)
    assert (d.epochs, d.lr, d.batch_size, d.lr_step_epochs) == (500, 1e-3, 128, 50)
    v = art.fit_config(art.VQVAE, "driving", paper)
    assert (v.epochs, v.lr, v.batch_size, v.lr_step_epochs) == (500, 5e-4, 128, 50)
    s = art.fit_config(art.VQVAE, "atari", TINY_BUDGET)
    assert (s.epochs, s.max_updates_per_epoch, s.batch_size) == (1, 1, 8)


def test_build_artefacts_trains_once_and_reuses(tiny_atari, tmp_path, monkeypatch):
    store = SimpleNamespace(artefacts_dir=tmp_path / "artefacts")
    needs = MethodRequirements(gaze_predictor=True, vqvae=True)
    first = art.build_artefacts(needs, store=store, device="cpu", progress=False, **_ctx(tiny_atari))
    gp_dir = tmp_path / "artefacts" / "gaze_predictor"
    (folder,) = list(gp_dir.iterdir())
    assert {p.name for p in folder.iterdir()} >= {"model.pt", "spec.json", "status.json"}
    assert not (folder / "lock").exists()
    status = json.loads((folder / "status.json").read_text())
    assert status["state"] == "done" and status["updates"] == 1 and "seconds" in status
    spec = json.loads((folder / "spec.json").read_text())
    assert spec["kind"] == "gaze_predictor" and spec["game"] == "Tiny" and spec["key"] == folder.name

    def boom(*a, **k):
        raise AssertionError("retrained a cached artefact")

    monkeypatch.setattr("gabril_bench.pretrain.predictor.train_gaze_predictor", boom)
    monkeypatch.setattr("gabril_bench.pretrain.vqvae.train_vqvae", boom)
    again = art.build_artefacts(needs, store=store, device="cpu", progress=False, **_ctx(tiny_atari))
    for a, b in ((first.gaze_predictor, again.gaze_predictor), (first.vqvae, again.vqvae)):
        sa, sb = a.state_dict(), b.state_dict()
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
        assert not any(p.requires_grad for p in b.parameters())
    assert again.extra["vqvae"]["key"] == first.extra["vqvae"]["key"]


def _dummy_build(counter, delay=0.0, fail=False):
    def build(heartbeat):
        counter.append(threading.get_ident())
        time.sleep(delay)
        heartbeat(1, 0.5)
        if fail:
            raise RuntimeError("boom")
        torch.manual_seed(len(counter))
        return GazePredictor(1), {"updates": 1}

    return build


def test_two_workers_build_an_artefact_once(tmp_path):
    calls, results = [], []
    folder = tmp_path / "gaze_predictor" / "k"

    def worker():
        model, _ = art.get_or_build(folder, art.GAZE_PREDICTOR, {"fit": {"epochs": 1}}, _dummy_build(calls, 0.5),
                                    poll_s=0.05)
        results.append(model)

    threads = [threading.Thread(target=worker) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and len(results) == 2
    a, b = (r.state_dict() for r in results)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_failed_build_is_recorded_and_retried(tmp_path):
    folder = tmp_path / "x"
    calls = []
    with pytest.raises(RuntimeError, match="boom"):
        art.get_or_build(folder, art.GAZE_PREDICTOR, {}, _dummy_build(calls, fail=True))
    status = json.loads((folder / "status.json").read_text())
    assert status["state"] == "failed" and "boom" in status["error"] and not (folder / "lock").exists()
    art.get_or_build(folder, art.GAZE_PREDICTOR, {}, _dummy_build(calls))
    assert json.loads((folder / "status.json").read_text())["state"] == "done" and len(calls) == 2


def test_stale_lock_of_a_dead_process_is_broken(tmp_path):
    folder = tmp_path / "y"
    folder.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (folder / "lock").write_text(json.dumps({"host": os.uname().nodename, "pid": dead.pid, "time": 0}))
    calls = []
    art.get_or_build(folder, art.GAZE_PREDICTOR, {}, _dummy_build(calls), poll_s=0.01)
    assert len(calls) == 1


def test_tiny_artefacts_for_the_conformance_kit(tiny_atari):
    info, demo, data = tiny_atari
    a = art.build_tiny_artefacts(MethodRequirements(gaze_predictor=True, vqvae=True), info=info, demo=demo)
    masks = predict_masks(a.gaze_predictor, data).float()
    assert masks.amax() > masks.amin()  # not clamped flat
    assert a.vqvae.quantizer.num_embeddings == 512
