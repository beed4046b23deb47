"""Held-out validation metrics: values, baselines, the explain measure, RNG and mode hygiene, the log file."""

from __future__ import annotations

import csv
import dataclasses
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from gabril_bench import registry
from gabril_bench.method import Artefacts, EncoderPolicy, Method
from gabril_bench.testing import tiny_demo, tiny_info
from gabril_bench.training.budgets import OptimConfig, get_budget
from gabril_bench.training.data import build_training_data
from gabril_bench.training.engine import _EpochLog, train_method
from gabril_bench.training.validation import (
    GAZE_KEYS,
    VAL_BATCH,
    copy_accuracy,
    majority_action,
    prepare_validation,
    validate,
    validation_keys,
)

CPU = torch.device("cpu")
OPTIM = OptimConfig(lr=1e-3, batch_size=16, lr_step_epochs=1)
BUDGET = dataclasses.replace(get_budget("smoke"), epochs=2, max_updates_per_epoch=2)


class ConstantGazePredictor(torch.nn.Module):
    """A fixed centre blob as the 'pretrained' gaze predictor (GMD needs one)."""

    def __init__(self):
        super().__init__()
        self.anchor = torch.nn.Parameter(torch.zeros(()), requires_grad=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        yy, xx = torch.linspace(-1, 1, h).view(h, 1), torch.linspace(-1, 1, w).view(1, w)
        return torch.exp(-(yy ** 2 + xx ** 2) / 0.1).expand(x.shape[0], x.shape[1], h, w).contiguous()


@pytest.fixture(scope="module")
def atari():
    info = tiny_info("atari", num_actions=4)
    # 4 x 40 steps: 156 samples, 8 held out
    return info, tiny_demo("atari", num_actions=4, episodes=4, length=40)


def _method(name: str, info, seed: int = 0):
    spec = registry.methods.get(name)
    artefacts = Artefacts(gaze_predictor=ConstantGazePredictor()) if name == "gmd" else None
    torch.manual_seed(seed)
    return spec.load()(spec.params.resolve({}, domain=info.domain), info, artefacts)


def test_majority_action_and_baseline_on_a_hand_built_split(atari):
    info, demo = atari
    assert majority_action(torch.tensor([2, 2, 1, 0, 2, 1])) == 2
    assert majority_action(torch.tensor([3, 1, 1, 3])) == 1  # a tie goes to the lowest action
    with pytest.raises(ValueError, match="non-empty"):
        majority_action(torch.tensor([], dtype=torch.long))
    data = build_training_data(demo, info, seed=0)
    actions = torch.zeros(data.num_samples, dtype=torch.long)
    data.train_idx, data.val_idx = torch.arange(0, 6), torch.arange(6, 10)
    actions[:6] = torch.tensor([2, 2, 1, 0, 2, 1])  # training majority: 2
    actions[6:10] = torch.tensor([2, 1, 2, 3])  # 2 of 4 held-out samples are 2
    data.actions = actions
    assert prepare_validation(data).baselines["val_majority_acc"] == 0.5
    out = validate(_method("bc", info), data, device=CPU)
    assert out["val_majority_acc"] == 0.5


def test_values_match_a_direct_computation_and_lie_in_range(atari):
    info, demo = atari
    data = build_training_data(demo, info, seed=1)
    method = _method("bc", info)
    out = validate(method, data, device=CPU, batch_size=3)  # several batches, one partial
    assert list(out) == list(validation_keys(True))
    method.eval()
    with torch.no_grad():
        logits = method(data.obs_uint8(data.val_idx).float() / 255.0)
    target = data.actions[data.val_idx]
    assert out["val_ce"] == pytest.approx(float(F.cross_entropy(logits, target)), rel=1e-5)
    assert out["val_acc"] == float((logits.argmax(1) == target).float().mean())
    assert 0 <= out["val_acc"] <= 1 and 0 <= out["val_majority_acc"] <= 1 and out["val_ce"] > 0
    assert -1 <= out["val_gaze_alignment"] <= 1 and out["val_gaze_kl"] >= 0
    assert validate(method, data, device=CPU, batch_size=512) == pytest.approx(out, rel=1e-5)


@pytest.mark.parametrize("name", ["bc", "cgl"])  # cgl (saran): its own attention head, not |z| summed
def test_gaze_alignment_is_the_explain_measure(atari, name):
    from gabril_bench.report.explain import LoadedPolicy, alignment, attention_maps

    info, demo = atari
    data = build_training_data(demo, info, seed=2)
    method = _method(name, info)
    out = validate(method, data, device=CPU)
    current = data.stack_index[data.val_idx][:, -1].numpy()
    keep = np.asarray(data.frame_gaze_valid)[current]
    idx = data.val_idx[torch.from_numpy(keep)]
    assert len(idx) > 0
    obs = data.obs_uint8(idx).numpy()
    gaze = data.gaze_masks(idx, current_only=True)[:, 0].numpy()
    maps = attention_maps(LoadedPolicy(method.eval(), {}, None, name), obs)
    scores = [alignment(m, g) for m, g in zip(maps, gaze)]
    assert out["val_gaze_alignment"] == pytest.approx(np.nanmean([s["pearson"] for s in scores]), abs=1e-5)
    assert out["val_gaze_kl"] == pytest.approx(np.mean([s["kl_gaze_attention"] for s in scores]), rel=1e-4)


def test_frame_masks_equal_the_full_table(atari):
    info, demo = atari
    data = build_training_data(demo, info, seed=0)
    ids = np.array([0, 5, 41, 40, 159, 80])
    partial = data.frame_masks(ids)  # full table not built: episode by episode
    assert data._mask_frames is None
    assert torch.equal(partial, data.mask_frames()[torch.from_numpy(ids)].float())
    assert torch.equal(data.frame_masks(ids), partial)  # and from the table once it exists


class NoisyPolicy(EncoderPolicy):
    """Draws from the global RNG even in eval mode (a third-party method may)."""

    def forward(self, obs):
        return super().forward(obs) + 1e-3 * torch.rand(obs.shape[0], self.info.num_actions)


def test_validation_leaves_rngs_and_modes_alone(atari):
    info, demo = atari
    data = build_training_data(demo, info, seed=0)
    noisy = NoisyPolicy(None, info)
    before = torch.get_rng_state()
    validate(noisy, data, device=CPU)
    assert torch.equal(torch.get_rng_state(), before)
    method = _method("gmd", info)
    method.train()
    method.gaze_predictor.eval()  # a submodule in its own mode must stay so
    validate(method, data, device=CPU)
    assert method.training and method.encoder.training and not method.gaze_predictor.training


def test_training_with_validation_is_bitwise_training_without(atari, tmp_path):
    info, demo = atari
    weights, results = [], []
    for flag in (True, False):
        data = build_training_data(demo, info, seed=3)
        method = _method("gmd", info, seed=3)
        result = train_method(method, data, optim=OPTIM, budget=BUDGET, seed=3, device=CPU, progress=False,
                              log_path=tmp_path / f"log-{flag}.csv", validation=flag)
        weights.append(method.state_dict())
        results.append(result)
        assert bool(result.validation) == flag
    for key, value in weights[0].items():
        assert torch.equal(value, weights[1][key]), key
    with open(tmp_path / "log-True.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    assert set(validation_keys(True)) <= set(rows[0])
    assert {k: float(v) for k, v in rows[-1].items() if k.startswith("val_")} == results[0].validation
    with open(tmp_path / "log-False.csv", newline="") as fh:
        assert not any(k.startswith("val_") for k in next(csv.DictReader(fh)))


@pytest.mark.parametrize("name", ["gmd", "agil", "visarl", "gmd+gabril"])
def test_predictor_methods_validate_on_the_precomputed_masks(atari, name):
    info, demo = atari
    data = build_training_data(demo, info, seed=0)
    predictor = ConstantGazePredictor()
    calls = []
    predictor.register_forward_hook(lambda *_: calls.append(1))
    spec = registry.methods.get(name)
    torch.manual_seed(0)
    method = spec.load()(spec.params.resolve({}, domain="atari"), info, Artefacts(gaze_predictor=predictor))
    extras = method.prepare(data)
    calls.clear()
    pre = validate(method, data, device=CPU, extras=extras)
    # the policy output reuses the frozen predictor's masks; only act() (what evaluation plays, for
    # val_act_acc) runs the predictor: once per held-out batch
    batches = -(-len(data.val_idx) // VAL_BATCH)
    assert len(calls) == batches
    calls.clear()
    online = validate(method, data, device=CPU)  # the test-time path for both: the predictor runs twice
    assert len(calls) == 2 * batches
    for key in ("val_ce", "val_gaze_alignment"):  # the same up to the float16 storage of the masks
        assert pre[key] == pytest.approx(online[key], rel=1e-2, abs=1e-3), key


class ActOnly(Method):
    """A third-party style method with ``act`` but no ``forward``: accuracy only."""

    def __init__(self, params, info, artefacts=None):
        super().__init__(params, info, artefacts)
        self.w = torch.nn.Parameter(torch.zeros(()))

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.full((obs.shape[0],), 1, dtype=torch.long)


def test_a_method_without_forward_gets_accuracy_not_cross_entropy(atari):
    info, demo = atari
    data = build_training_data(demo, info, seed=0)
    out = validate(ActOnly(None, info), data, device=CPU)
    assert math.isnan(out["val_ce"]) and math.isnan(out["val_gaze_alignment"])
    assert out["val_acc"] == float((data.actions[data.val_idx] == 1).float().mean())


def test_no_held_out_samples_gives_nan(atari):
    info, demo = atari
    data = build_training_data(demo, dataclasses.replace(info, val_ratio=1.0), seed=0)
    assert len(data.val_idx) == 0
    out = validate(_method("bc", info), data, device=CPU)
    assert all(math.isnan(v) for v in out.values())


def test_encoder_policy_shares_one_pass_only_when_it_is_the_same_computation(atari):
    info, demo = atari
    data = build_training_data(demo, info, seed=0)
    x = data.obs_uint8(data.val_idx[:4]).float() / 255.0
    for name in ("bc", "cgl", "gmd"):
        method = _method(name, info).eval()
        with torch.no_grad():
            out, att = method.validation_outputs(x)
            assert torch.allclose(out, method.policy_output(x)) and torch.allclose(att, method.attention(x))

    class Shifted(EncoderPolicy):  # redefines the output: the shared pass must not be used
        def forward(self, obs):
            return super().forward(obs) + 1.0

    method = Shifted(None, info).eval()
    with torch.no_grad():
        assert torch.allclose(method.validation_outputs(x)[0], EncoderPolicy.forward(method, x) + 1.0)


def test_driving_reports_action_mse_and_mean_baseline(tmp_path):
    info = dataclasses.replace(tiny_info("driving"), val_ratio=0.75)  # the real split holds out 0.01 %
    demo = tiny_demo("driving", episodes=1, length=12)
    data = build_training_data(demo, info, seed=0)
    method = _method("bc", info)
    budget = dataclasses.replace(BUDGET, epochs=1, max_updates_per_epoch=1)
    result = train_method(method, data, optim=dataclasses.replace(OPTIM, batch_size=4), budget=budget, seed=0,
                          device=CPU, progress=False, log_path=tmp_path / "log.csv")
    val = result.validation
    assert list(val) == list(validation_keys(False)) and not set(val) & {"val_ce", "val_acc"}
    method.eval()
    with torch.no_grad():
        pred = method(data.obs_uint8(data.val_idx).float() / 255.0)
    target = data.actions[data.val_idx]
    assert val["val_action_mse"] == pytest.approx(float(F.mse_loss(pred, target)), rel=1e-5)
    mean = data.actions[data.train_idx].mean(0, keepdim=True)
    assert val["val_mean_action_mse"] == pytest.approx(float(((target - mean) ** 2).mean()), rel=1e-5)
    for key in GAZE_KEYS:
        assert key in val
    with open(tmp_path / "log.csv", newline="") as fh:
        assert "val_action_mse" in next(csv.DictReader(fh))


def test_epoch_log_keeps_one_header_when_old_rows_lack_the_new_columns(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("epoch,lr,loss\n1,0.1,2.0\n2,0.1,1.5\n")
    log = _EpochLog(path, [{"epoch": "1", "lr": "0.1", "loss": "2.0"}])  # resumed after epoch 1
    assert path.read_text().count("\n") == 3  # untouched until the first new row
    log.write({"epoch": 2, "lr": 0.05, "loss": 1.4, "val_acc": 0.5})
    log.close()
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["epoch", "lr", "loss", "val_acc"]
    assert [r["epoch"] for r in rows] == ["1", "2"] and rows[0]["val_acc"] == "" and rows[1]["val_acc"] == "0.5"


def test_act_accuracy_measures_what_evaluation_plays(atari):
    """val_act_acc follows act(): a BC whose act() ignores its input keeps its val_acc but not its act accuracy."""
    from gabril_bench_methods.bc.model import BC

    class ConstantAct(BC):
        def act(self, obs):
            return torch.full((obs.shape[0],), 2, dtype=torch.long)

    info, demo = atari
    data = build_training_data(demo, info, seed=0)
    params = registry.methods.get("bc").params.resolve({}, domain="atari")
    torch.manual_seed(0)
    honest = BC(params, info)
    torch.manual_seed(0)
    constant = ConstantAct(params, info)
    a, b = validate(honest, data, device=CPU), validate(constant, data, device=CPU)
    assert a["val_act_acc"] == a["val_acc"]  # BC's act is the argmax of its logits
    assert b["val_acc"] == a["val_acc"] and b["val_ce"] == a["val_ce"]
    expected = float((data.actions[data.val_idx] == 2).float().mean())
    assert b["val_act_acc"] == pytest.approx(expected)


def test_copy_accuracy_is_the_expert_repeating_its_previous_action(atari):
    info, demo = atari
    data = build_training_data(demo, info, seed=3)
    # directly from the demonstrations: sample i's action against the same episode's action one step earlier
    actions = np.asarray(demo.actions)
    t_in_ep = np.concatenate([np.arange(n) for n in demo.lengths])
    keep = np.nonzero(t_in_ep >= 1)[0]  # the official loader drops each episode's first step (drop_first)
    held = data.val_idx.numpy()
    expected = float(np.mean([actions[keep[i]] == actions[keep[i] - 1] for i in held]))
    assert prepare_validation(data).baselines["val_copy_acc"] == pytest.approx(expected)
    # on the normal variant no digit is drawn, yet the baseline is there
    assert not info.confounded and bool((data.prev_actions == -1).all())
    data.actions = data.actions.clone()
    data.expert_prev_actions = torch.tensor([1, 1, 2, -1] + [0] * (data.num_samples - 4))
    data.actions[:4] = torch.tensor([1, 2, 2, 3])
    assert copy_accuracy(data, torch.arange(4)) == pytest.approx(2 / 3)  # the -1 (no previous step) is left out
    assert math.isnan(copy_accuracy(data, torch.tensor([3])))


def test_copy_accuracy_equals_the_digit_on_the_confounded_variant():
    info = tiny_info("atari", num_actions=4, confounded=True)
    demo = tiny_demo("atari", num_actions=4, episodes=3, length=30)
    data = build_training_data(demo, info, seed=0)
    held = data.val_idx
    shown = data.prev_actions[held]
    digit = float((data.actions[held][shown >= 0] == shown[shown >= 0]).float().mean())
    assert prepare_validation(data).baselines["val_copy_acc"] == pytest.approx(digit)
