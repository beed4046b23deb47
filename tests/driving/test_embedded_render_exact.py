"""The renderer's fast paths draw bitwise the same frames as the straightforward renderer (issue 17 item 4).

:func:`_reference_frame` is the renderer as it was before the speed work: every vehicle sprite drawn by
highway-env's ``VehicleGraphics.display``, the frame copied out with ``surfarray.array3d``, and the visual
conditions applied with float arithmetic on every frame. The test steps several scenarios (seen and unseen:
clear, night, rain, fog and dusk, with and without the confounded indicator) and compares every frame.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("highway_env")
pytest.importorskip("pygame")

from gabril_bench_tasks.driving.embedded import FRAME_H, FRAME_W  # noqa: E402
from gabril_bench_tasks.driving.embedded import env as env_mod  # noqa: E402
from gabril_bench_tasks.driving.embedded.env import EmbeddedDrivingEnv, draw_control_indicator  # noqa: E402
from gabril_bench_tasks.driving.embedded.scenarios import get_scenario  # noqa: E402


def _reference_post_process(img: np.ndarray, visual: str, ego_px: np.ndarray) -> np.ndarray:
    if visual == "clear":
        return img
    f = img.astype(np.float32)
    yy, xx = np.mgrid[0:FRAME_H, 0:FRAME_W]
    if visual == "night":
        d2 = ((xx - ego_px[0]) / 90.0) ** 2 + ((yy - ego_px[1]) / 70.0) ** 2
        f = f * (0.28 + 0.35 * np.exp(-d2)[..., None]) * np.array([0.9, 0.95, 1.15], dtype=np.float32)
    elif visual == "rain":
        f = f * 0.82 + 12.0
    elif visual == "fog":
        a = np.clip(0.25 + 0.55 * np.sqrt((xx - ego_px[0]) ** 2 + (yy - ego_px[1]) ** 2) / 160.0, 0.0, 0.85)
        a = a[..., None]
        f = f * (1 - a) + 205.0 * a
    elif visual == "dusk":
        f = f * np.array([0.95, 0.78, 0.62], dtype=np.float32) + np.array([18.0, 6.0, 0.0], dtype=np.float32)
    elif visual == "inverted":
        f = 255.0 - f
    return np.clip(f, 0, 255).astype(np.uint8)


def _reference_frame(env: EmbeddedDrivingEnv, rng: np.random.Generator) -> np.ndarray:
    """The current state's RGB frame, drawn the straightforward way on the env renderer's own surfaces."""
    import pygame
    from highway_env.vehicle.graphics import VehicleGraphics

    r, road, ego = env.renderer, env.road, env.ego
    r.set_view(ego)
    canvas = r.canvas
    square = canvas.get_width()
    canvas.origin = r.center - (square / 2) / r.scaling
    canvas.fill(r.palette.grass)
    dest = np.floor((r.layer_origin - canvas.origin) * r.scaling).astype(int)
    canvas.blit(r.layer, (int(dest[0]), int(dest[1])))
    for obj in road.objects:
        env_mod._draw_object(canvas, obj)
    for v in road.vehicles:
        if v is not ego:
            VehicleGraphics.display(v, canvas, offscreen=True)
    VehicleGraphics.display(ego, canvas, offscreen=True)
    rot = pygame.transform.rotate(canvas, math.degrees(r.heading))
    rw, rh = rot.get_size()
    frame = pygame.Surface((FRAME_W, FRAME_H))
    frame.blit(rot, (-((rw - FRAME_W) // 2), -((rh - FRAME_H) // 2)))
    if r.spec.visual == "rain":
        env_mod._rain_streaks(frame, rng)
    img = np.ascontiguousarray(np.moveaxis(pygame.surfarray.array3d(frame), 0, 1))
    rgb = _reference_post_process(img, r.spec.visual, r.ego_px)
    if env.confounded:
        draw_control_indicator(rgb, env.last_control)
    return rgb


CASES = [("intersection", "seen", False), ("merge", "seen", True), ("highway", "seen", False),
         ("roundabout", "seen", True), ("intersection", "unseen", True), ("merge", "unseen", False),
         ("highway", "unseen", True), ("roundabout", "unseen", False)]


@pytest.mark.parametrize("name,split,confounded", CASES)
def test_frames_match_the_reference_renderer(name: str, split: str, confounded: bool) -> None:
    spec = get_scenario(name, split)
    env = EmbeddedDrivingEnv(spec, confounded=confounded)
    env.reset(400)
    controls = [np.array([0.6, 0.0, 0, 0, 0, 0, 0], np.float32), np.array([0.4, 0.25, 0, 0, 0, 0, 0], np.float32),
                np.array([0.0, -0.2, 1, 0, 0, 0, 0], np.float32)]
    compared = 0
    for t in range(45):
        if env.done:
            env.reset(401 + t)
        env.step(controls[t % 3])
        state = np.random.get_state()
        env.visual_rng = np.random.default_rng(t)  # the same rain streaks for both renderers
        fast = env.render_rgb()
        ref = _reference_frame(env, np.random.default_rng(t))
        np.random.set_state(state)
        assert fast.dtype == np.uint8 and fast.shape == (FRAME_H, FRAME_W, 3)
        assert np.array_equal(fast, ref), f"{spec.key} step {t}: {int((fast != ref).any(-1).sum())} pixels differ"
        compared += 1
    assert compared == 45


@pytest.mark.parametrize("visual", sorted(env_mod.VISUAL_CONDITIONS))
def test_post_processing_matches_the_float_arithmetic(visual: str) -> None:
    """Every condition (``inverted`` too, which no scenario uses) on random frames and on every value."""
    rng = np.random.default_rng(3)
    ego_px = np.array([env_mod.EGO_X * FRAME_W, 0.5 * FRAME_H])
    frames = [rng.integers(0, 256, (FRAME_H, FRAME_W, 3), dtype=np.uint8),
              np.broadcast_to(np.arange(256, dtype=np.uint8).repeat(225)[:FRAME_H * FRAME_W].reshape(
                  FRAME_H, FRAME_W)[..., None], (FRAME_H, FRAME_W, 3)).copy()]
    for img in frames:
        assert np.array_equal(env_mod._post_process(img.copy(), visual, ego_px),
                              _reference_post_process(img.copy(), visual, ego_px))
