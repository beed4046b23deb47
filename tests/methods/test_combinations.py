"""GMD+GABRIL and OREO+GABRIL: the GABRIL regulariser on the unmasked map, dropout on the BC path."""

import torch
import torch.nn.functional as F
from methods_testlib import StubPredictor, build, make_batch

from gabril_bench.method import Artefacts
from gabril_bench.nets.attention import gaze_regularizer
from gabril_bench.nets.dropout import apply_gmd, apply_oreo, gmd_keep_map, oreo_position_mask
from gabril_bench.pretrain.vqvae import VQVAE


def test_gmd_gabril_loss(tiny_atari):
    info, _, data = tiny_atari
    pred = StubPredictor()
    m = build("gmd+gabril", info, Artefacts(gaze_predictor=pred), preset="reg")
    assert m.params.target == "reg" and m.params.gmd_source == "predicted"
    extras = m.prepare(data)
    idx = torch.arange(8)
    batch = make_batch(data, idx, extras)
    m.train()
    torch.manual_seed(5)
    loss = m.loss(batch).loss
    torch.manual_seed(5)
    z = m.encoder(batch.obs)
    reg = gaze_regularizer(z, data.gaze_masks(idx, current_only=True), data.gaze_valid[idx])
    keep = gmd_keep_map(extras["pred_masks"][idx].float(), (8, 8))
    bc = F.cross_entropy(m.head(apply_gmd(z, keep, True)), batch.actions)
    torch.testing.assert_close(loss, bc + 10.0 * reg)
    # evaluation: GMD scaled by the keep map of the predictor run online
    m.eval()
    calls = pred.calls
    with torch.no_grad():
        feats = m.features(batch.obs)
    assert pred.calls > calls
    keep = gmd_keep_map(pred(batch.obs)[:, -1:], (8, 8), normalize="per-sample")  # per sample at evaluation
    torch.testing.assert_close(feats, m.encoder(batch.obs) * keep)


def test_gmd_gabril_human_source_reads_human_masks(tiny_atari):
    info, _, data = tiny_atari
    m = build("gmd+gabril", info, Artefacts(gaze_predictor=StubPredictor()), gmd_source="human", target="teacher")
    extras = m.prepare(data)
    idx = torch.arange(8)
    batch = make_batch(data, idx, extras)
    torch.manual_seed(2)
    loss = m.loss(batch).loss
    torch.manual_seed(2)
    z = m.encoder(batch.obs)
    reg = gaze_regularizer(z, extras["pred_masks"][idx].float(), None)  # teacher: every frame
    keep = gmd_keep_map(data.gaze_masks(idx, current_only=True), (8, 8))
    bc = F.cross_entropy(m.head(apply_gmd(z, keep, True)), batch.actions)
    torch.testing.assert_close(loss, bc + 10.0 * reg)


def test_oreo_gabril_loss(tiny_atari):
    info, _, data = tiny_atari
    torch.manual_seed(0)
    vq = VQVAE(1).eval()
    m = build("oreo+gabril", info, Artefacts(vqvae=vq), preset="reg")
    extras = m.prepare(data)
    idx = torch.arange(8)
    batch = make_batch(data, idx, extras)
    torch.manual_seed(9)
    loss = m.loss(batch).loss
    torch.manual_seed(9)
    z = m.encoder(batch.obs)
    reg = gaze_regularizer(z, data.gaze_masks(idx, current_only=True), data.gaze_valid[idx])  # unmasked, B rows
    mask = oreo_position_mask(extras["codes"][idx], (8, 8), num_masks=5, prob=0.5)
    bc = F.cross_entropy(m.head(apply_oreo(z, mask, 5, 0.5)), batch.actions.repeat(5))
    torch.testing.assert_close(loss, bc + 10.0 * reg)


def test_gmd_gabril_atari_default_is_teacher_with_predicted_masks(tiny_atari):
    """The official Atari ``--dp_method=GMD`` run: Teacher target and GMD on the predictor's masks."""
    info, _, data = tiny_atari
    m = build("gmd+gabril", info, Artefacts(gaze_predictor=StubPredictor()))
    assert (m.params.target, m.params.gmd_source) == ("teacher", "predicted")
    extras = m.prepare(data)
    idx = torch.arange(8)
    batch = make_batch(data, idx, extras)
    torch.manual_seed(4)
    loss = m.loss(batch).loss
    assert not batch.gaze_reads  # no human gaze at all
    torch.manual_seed(4)
    z = m.encoder(batch.obs)
    pred = extras["pred_masks"][idx].float()
    reg = gaze_regularizer(z, pred, None)
    bc = F.cross_entropy(m.head(apply_gmd(z, gmd_keep_map(pred, (8, 8)), True)), batch.actions)
    torch.testing.assert_close(loss, bc + 10.0 * reg)


def test_oreo_gabril_default_is_teacher(tiny_atari):
    info, _, data = tiny_atari
    torch.manual_seed(0)
    vq = VQVAE(1).eval()
    m = build("oreo+gabril", info, Artefacts(vqvae=vq, gaze_predictor=StubPredictor()))
    assert m.params.target == "teacher"
    extras = m.prepare(data)
    idx = torch.arange(8)
    batch = make_batch(data, idx, extras)
    torch.manual_seed(9)
    loss = m.loss(batch).loss
    assert not batch.gaze_reads
    torch.manual_seed(9)
    z = m.encoder(batch.obs)
    reg = gaze_regularizer(z, extras["teacher_masks"][idx].float(), None)
    mask = oreo_position_mask(extras["codes"][idx], (8, 8), num_masks=5, prob=0.5)
    bc = F.cross_entropy(m.head(apply_oreo(z, mask, 5, 0.5)), batch.actions.repeat(5))
    torch.testing.assert_close(loss, bc + 10.0 * reg)
