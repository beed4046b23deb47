"""GRIL: gaze head on the pre_actor output, MSE to the current-frame coordinates of valid samples only."""

import torch
import torch.nn.functional as F
from methods_testlib import build, make_batch


def test_loss_on_valid_samples_only(tiny_atari):
    info, _, data = tiny_atari
    m = build("gril", info)
    assert [type(layer).__name__ for layer in m.gaze_head] == ["Linear", "ReLU", "Linear"]
    assert m.gaze_head[0].in_features == 256 and m.gaze_head[-1].out_features == 2
    idx = torch.arange(8)
    valid = data.gaze_valid[idx]
    assert 0 < int(valid.sum()) < len(idx)
    loss = m.loss(make_batch(data, idx)).loss
    with torch.no_grad():
        h = m.head.pre_actor(m.encoder(make_batch(data, idx).obs))
        ce = F.cross_entropy(m.head.actor(h), data.actions[idx])
        mse = F.mse_loss(m.gaze_head(h[valid]), data.gaze_xy[idx][valid])
    torch.testing.assert_close(loss.detach(), ce + 10.0 * mse)
    # changing the coordinates of invalid samples does not change the loss
    saved = data.gaze_xy.clone()
    try:
        data.gaze_xy[idx[~valid]] = 0.0
        data.gaze_xy[idx[~valid]] += 0.99
        torch.testing.assert_close(m.loss(make_batch(data, idx)).loss, loss)
    finally:
        data.gaze_xy.copy_(saved)
