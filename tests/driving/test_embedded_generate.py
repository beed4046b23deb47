"""Embedded driving: synthetic demonstrations in the official CARLA layout (write -> read round trip)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("highway_env")

from gabril_bench_tasks.driving.embedded.generate import (  # noqa: E402
    load_synthetic_driving,
    synthesize_driving,
)

from gabril_bench.data.gabril_carla import read_gabril_carla  # noqa: E402
from gabril_bench.data.safe_load import safe_load  # noqa: E402


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    root = synthesize_driving("seen", episodes_per_route=2, seed=0, out_dir=out, progress=False,
                              routes=["merge"], max_demo_steps=25)
    return out, root


def test_layout_and_metadata(tiny):
    out, root = tiny
    assert root.parent.parent.name == "synthetic-driving" and root.parent.name.startswith("v")
    meta = json.loads((root / "metadata.json").read_text())
    assert meta["source"] == "synthetic" and meta["format"] == "gabril-carla"
    eps = meta["routes"]["102"]["episodes"]
    assert [e["index"] for e in eps] == [0, 1] and eps[0]["seed"] == 200
    folder = root / "route_102" / f"seed_{eps[0]['seed']}"
    obs = safe_load(folder / "observations.pt")
    acts = safe_load(folder / "actions.pt")
    gaze = safe_load(folder / "gaze.pt")
    assert obs.shape == (25, 180, 320, 3) and obs.dtype == np.uint8  # RGB, the reader grayscales
    assert acts["actions"].shape == (25, 7) and len(acts["timestamps"]) == 25
    assert acts["timestamps"][1] == pytest.approx(0.1)
    assert len(gaze) == 25 and all(len(g) == 3 for g in gaze)
    assert not list(root.glob("route_*/.tmp-*"))


def test_round_trip_through_the_carla_reader(tiny):
    _, root = tiny
    demo = load_synthetic_driving(root, [102], 2)
    assert demo.num_episodes == 2 and demo.frames.shape == (50, 180, 320) and demo.actions.shape == (50, 7)
    assert demo.meta["source"] == "synthetic"
    rgb = read_gabril_carla(root, routes=[102], grayscale=False)
    np.testing.assert_array_equal(demo.frames[:25], (rgb.frames[:25].astype(np.uint16).sum(-1) // 3))
    assert ((demo.gaze_xy >= 0) & (demo.gaze_xy <= 1)).all()
    a = demo.actions
    assert ((a[:, 0] >= 0) & (a[:, 0] <= 1)).all() and set(np.unique(a[:, 2])) <= {0.0, 1.0}


def test_cached_and_deterministic(tiny, tmp_path):
    out, root = tiny
    again = synthesize_driving("seen", episodes_per_route=2, seed=0, out_dir=out, progress=False,
                               routes=["merge"], max_demo_steps=25)
    assert again == root
    other = synthesize_driving("seen", episodes_per_route=1, seed=0, out_dir=tmp_path, progress=False,
                               routes=[102], max_demo_steps=25)
    assert other.name == root.name  # same settings, same hash
    a = load_synthetic_driving(root, [102], 1)
    b = load_synthetic_driving(other, [102], 1)
    np.testing.assert_array_equal(a.frames, b.frames)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.gaze_xy, b.gaze_xy)


def test_unknown_route_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not a seen route"):
        synthesize_driving("seen", episodes_per_route=1, out_dir=tmp_path, routes=[201], progress=False)
