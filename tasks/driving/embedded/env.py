"""The embedded driving simulator: highway-env traffic, CARLA-style controls, camera-like frames, route scoring.

**Controls.** An action is the CARLA 7-vector ``[throttle, steer, brake, hand_brake, reverse, manual_gear_shift,
gear]``. Policy outputs are first decoded like the official CARLA agent (:func:`decode_policy_output`:
throttle clipped to [0, 1], steer to [-1, 1], brake binary ``> 0.8``, the flags ``> 0.5``, manual gear forced off),
then mapped onto highway-env's kinematic bicycle model (``Vehicle.action = {acceleration, steering}``):

* acceleration [m/s^2] = ``A_THROTTLE * throttle - A_BRAKE * brake - K_DRAG * speed`` (brake 1 when the hand
  brake is on; with ``reverse`` the throttle pushes backwards, down to ``-REVERSE_MAX_SPEED``; otherwise the
  speed never goes below 0). Full throttle settles at ``A_THROTTLE / K_DRAG`` = 40 m/s; throttle 0 coasts.
* front-wheel angle [rad] = ``steer * STEER_MAX`` (45 degrees at full lock). Positive steer turns right, as in
  CARLA (highway-env's y axis points down the screen, so a positive heading rate is a right turn on screen).
* ``manual_gear_shift`` and ``gear`` have no effect (the official agent forces manual shifting off).

**Time.** The policy acts at ``POLICY_HZ`` = 10 Hz; traffic and ego are integrated at 20 Hz (2 sub-steps).
A route run lasts at most ``ScenarioSpec.time_limit_s`` (40-65 s: 400-650 steps).

**Frames.** 180 x 320 RGB, drawn with highway-env's lane and vehicle graphics over a drivable-area layer
(asphalt on grass). The view is top-down in the ego's frame and *forward-looking*, a stand-in for the front
camera: the ego always points right and sits at (0.18 W, 0.5 H), so the road ahead fills 82 % of the frame
(65 m ahead, +-22 m to the sides at 4 px/m); the driver's left is up. Visual conditions (:data:`VISUAL_CONDITIONS`) recolour or post-process the
RGB frame. Observations are the channel mean truncated to uint8 (as the official CARLA loader grayscales),
stacked as ``(2, 180, 320)``, current frame last, the first frame repeated at reset.

**Scoring** (Leaderboard 2.0 keys, see :mod:`gabril_bench_tasks.driving_common.score`): route completion is the progress
along the route centre line over its length (0-100). A collision with a vehicle (``collisions_vehicle``) or
with the ramp barrier or the road edge (``collisions_layout``: the ego's centre more than 2.5 m beyond the edge
of every lane) **ends the run** (CARLA would let it go on). ``outside_route_lanes`` is the distance driven off the
lanes (centre more than 1 m beyond every lane edge: highway-env's junction lanes leave small seams), against the
traffic direction, or away from the route's lanes, as a percentage of the completed route.
``stop_infraction``: passing a stop line (the junction scenario's minor road) without halting (< 0.3 m/s)
with the front bumper within 6 m before it. ``min_speed_infractions``: at 4 checkpoints along the route, the ego's mean speed as a percentage of the mean
speed of the traffic on the ego's road (same lane edge, same direction, within 40 m), recorded when below 100. Running out of time ends the run
with ``route_timeout``; more than ``tolerance + 10`` m away from the route ends it with ``route_dev``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import FRAME_H, FRAME_STACK, FRAME_W, POLICY_HZ, SIMULATION_HZ
from .scenarios import ScenarioSpec, build_scene

# ----------------------------------------------------------------------------- control mapping
A_THROTTLE = 4.0  # m/s^2 at full throttle (before drag)
A_BRAKE = 5.0  # m/s^2 at full brake
K_DRAG = 0.1  # 1/s: linear drag (full throttle settles at 40 m/s)
STEER_MAX = math.pi / 4  # rad of front-wheel angle at steer = +-1
REVERSE_MAX_SPEED = 3.0  # m/s
OFFROAD_CRASH_MARGIN = 2.5  # m beyond a lane edge that counts as hitting the layout
LANE_SEAM_TOLERANCE = 1.0  # m beyond a lane edge still counted as on the lane (lane seams at junctions)
MIN_SPEED_RADIUS = 40.0  # m: "surrounding traffic" of the min-speed criterion
MIN_SPEED_CHECKPOINTS = 4
DEVIATION_MARGIN = 10.0  # m beyond the lateral tolerance that ends the run (route deviation)
STOP_AREA_M = 6.0  # a stop sign needs a halt with the front bumper within this distance before the line
STOP_SPEED = 0.3  # m/s that counts as a halt
EGO_HALF_LENGTH = 2.5
ACTION_DIM = 7


#: The official CARLA agent's brake threshold: a raw brake output above it is a full brake.
BRAKE_THRESHOLD = 0.8


def decode_policy_output(raw: np.ndarray, *, binary_brake: bool = True,
                         brake_threshold: float = BRAKE_THRESHOLD) -> np.ndarray:
    """Decode raw policy outputs ``(B, 7)`` (or ``(7,)``) like the official CARLA agent.

    throttle = clip(v0, 0, 1); steer = clip(v1, -1, 1); brake = 1 if v2 > ``brake_threshold`` else 0 (with
    ``binary_brake=False``: clip(v2, 0, 1)); hand_brake / reverse = v > 0.5; manual_gear_shift forced to 0;
    gear = int(v6).
    """
    a = np.asarray(raw, dtype=np.float64)
    single = a.ndim == 1
    a = np.atleast_2d(a)
    if a.shape[1] != ACTION_DIM:
        raise ValueError(f"driving actions must have {ACTION_DIM} entries, got shape {a.shape}")
    out = np.zeros_like(a, dtype=np.float32)
    a = np.nan_to_num(a, nan=0.0, posinf=1e6, neginf=-1e6)
    out[:, 0] = np.clip(a[:, 0], 0.0, 1.0)
    out[:, 1] = np.clip(a[:, 1], -1.0, 1.0)
    out[:, 2] = (a[:, 2] > brake_threshold).astype(np.float32) if binary_brake else np.clip(a[:, 2], 0.0, 1.0)
    out[:, 3] = (a[:, 3] > 0.5).astype(np.float32)
    out[:, 4] = (a[:, 4] > 0.5).astype(np.float32)
    out[:, 5] = 0.0
    out[:, 6] = np.trunc(np.clip(a[:, 6], -1e6, 1e6))
    return out[0] if single else out


def control_to_dynamics(control: np.ndarray, speed: float) -> tuple[float, float]:
    """(acceleration m/s^2, front-wheel angle rad) of a decoded CARLA control at ``speed`` (see module doc)."""
    throttle = float(np.clip(control[0], 0.0, 1.0))
    steer = float(np.clip(control[1], -1.0, 1.0))
    brake = float(np.clip(control[2], 0.0, 1.0))
    if control[3] > 0.5:
        brake = 1.0
    direction = -1.0 if control[4] > 0.5 else 1.0
    accel = direction * A_THROTTLE * throttle - K_DRAG * speed
    if abs(speed) > 1e-6:
        accel -= math.copysign(A_BRAKE * brake, speed)
    return accel, steer * STEER_MAX


# ----------------------------------------------------------------------------- rendering
@dataclass(frozen=True)
class Palette:
    grass: tuple[int, int, int] = (105, 150, 85)  # mean 113
    asphalt: tuple[int, int, int] = (72, 72, 76)  # mean 73
    lines: tuple[int, int, int] = (245, 245, 245)


#: visual condition -> (palette, post-processing name). Stand-ins for CARLA's weather and lighting presets.
VISUAL_CONDITIONS: dict[str, Palette] = {
    "clear": Palette(),
    "night": Palette(),
    "rain": Palette(grass=(85, 120, 75), asphalt=(55, 58, 64)),
    "fog": Palette(),
    "dusk": Palette(grass=(60, 70, 95), asphalt=(120, 108, 100), lines=(235, 215, 160)),
    "inverted": Palette(),
}

_LAYER_CACHE: dict[tuple, tuple[Any, np.ndarray]] = {}


_MODULES: dict[str, Any] = {}


def _pygame():
    """pygame, imported on first use (without its banner)."""
    if "pygame" not in _MODULES:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        _MODULES["pygame"] = pygame
    return _MODULES["pygame"]


def _graphics():
    """(VehicleGraphics, the classes highway-env draws with tyres), imported on first use."""
    if "graphics" not in _MODULES:
        from highway_env.vehicle.dynamics import BicycleVehicle
        from highway_env.vehicle.graphics import VehicleGraphics
        from highway_env.vehicle.kinematics import Vehicle

        _MODULES["graphics"] = (VehicleGraphics, (Vehicle, BicycleVehicle))
    return _MODULES["graphics"]


EGO_X = 0.18  # the ego's horizontal position in the frame (fraction of the width), vertically centred
_SQUARE = 368  # side of the world-aligned canvas: >= the frame diagonal, so any rotation covers the frame


class Renderer:
    """Draws a scene's frames in the ego's frame: heading to the right, ego at (0.18 W, 0.5 H).

    A world-aligned square canvas (cached static road layer, then highway-env's vehicle graphics) is rotated
    by the ego heading and the 320 x 180 frame is cut from its centre. The road ahead fills about 80 % of the
    frame width (65 m ahead at 4 px/m); the driver's left is up, right is down (no mirroring).
    """

    def __init__(self, spec: ScenarioSpec, road, stop_lanes: tuple = ()) -> None:
        pygame = _pygame()
        from highway_env.road.graphics import WorldSurface

        self.spec = spec
        self.scaling = float(spec.scaling)
        self.palette = VISUAL_CONDITIONS[spec.visual]
        self.size = (FRAME_W, FRAME_H)
        self.stop_lanes = tuple(stop_lanes)
        key = (spec.name, spec.lanes, spec.visual, self.scaling, self.stop_lanes)
        if key not in _LAYER_CACHE:
            _LAYER_CACHE[key] = self._build_layer(road)
        self.layer, self.layer_origin = _LAYER_CACHE[key]
        palette = self.palette

        class _Surface(WorldSurface):
            WHITE = palette.lines

        self.canvas = _Surface((_SQUARE, _SQUARE), 0, pygame.Surface((_SQUARE, _SQUARE)))
        self.canvas.scaling = self.scaling
        self.center = np.zeros(2)
        self.heading = 0.0
        self.ego_px = np.array([EGO_X * FRAME_W, 0.5 * FRAME_H])

    def _build_layer(self, road):
        pygame = _pygame()
        from highway_env.road.graphics import LaneGraphics, WorldSurface

        lanes = [lane for tos in road.network.graph.values() for ls in tos.values() for lane in ls]
        edges = []
        for lane in lanes:
            n = max(2, int(lane.length / 1.5) + 2)
            ss = np.linspace(0.0, lane.length, n)
            w = lane.width_at(0.0) / 2 + 0.15
            left = np.array([lane.position(s, -w) for s in ss])
            right = np.array([lane.position(s, w) for s in ss])
            edges.append(np.concatenate([left, right[::-1]]))
        allp = np.concatenate(edges)
        lo = allp.min(axis=0) - 5.0
        hi = allp.max(axis=0) + 5.0
        size = tuple(int(v) for v in np.ceil((hi - lo) * self.scaling))
        palette = self.palette

        class _Surface(WorldSurface):
            WHITE = palette.lines

        layer = _Surface(size, 0, pygame.Surface(size))
        layer.scaling = self.scaling
        layer.origin = lo.copy()
        layer.fill(palette.grass)
        for poly in edges:
            pygame.draw.polygon(layer, palette.asphalt, [layer.vec2pix(p) for p in poly])
        for lane in lanes:
            LaneGraphics.display(lane, layer)
        for idx in self.stop_lanes:  # stop lines: a thick bar across the lane end
            lane = road.network.get_lane(idx)
            s_end = lane.length - 0.6
            w = lane.width_at(s_end) / 2
            pygame.draw.line(layer, palette.lines, layer.vec2pix(lane.position(s_end, -w)),
                             layer.vec2pix(lane.position(s_end, w)), max(2, layer.pix(0.6)))
        return layer, lo

    def set_view(self, ego) -> None:
        """Place the view for the ego's current pose (frame centre ahead of the ego)."""
        self.heading = float(ego.heading)
        u = np.array([math.cos(self.heading), math.sin(self.heading)])
        self.center = np.asarray(ego.position, dtype=np.float64) + u * ((0.5 - EGO_X) * FRAME_W / self.scaling)

    def render(self, road, ego, rng: np.random.Generator | None = None) -> np.ndarray:
        """RGB ``(180, 320, 3)`` uint8 frame of the current state (visual condition applied), a new array.

        Bitwise the frame of drawing every vehicle with highway-env's ``VehicleGraphics.display`` and copying
        the frame out with ``surfarray`` (tests/driving/test_embedded_render_exact.py), with less work: vehicles
        whose sprite cannot reach the frame are skipped, sprites are drawn once per look (:func:`_sprite`), the
        frame is read as one RGB byte string from the rotated canvas, and colour-only conditions are a lookup.
        """
        pygame = _pygame()

        self.set_view(ego)
        canvas = self.canvas
        canvas.origin = self.center - (_SQUARE / 2) / self.scaling
        canvas.fill(self.palette.grass)
        dest = np.floor((self.layer_origin - canvas.origin) * self.scaling).astype(int)
        canvas.blit(self.layer, (int(dest[0]), int(dest[1])))
        for obj in road.objects:
            _draw_object(canvas, obj)
        others = [v for v in road.vehicles if v is not ego]
        if others:
            px = self.world_to_pixels(np.array([v.position for v in others], dtype=np.float64))
            for v, (x, y) in zip(others, px):
                reach = _SPRITE_REACH * self.scaling * (v.LENGTH + 2.0)
                if -reach < x < FRAME_W + reach and -reach < y < FRAME_H + reach:
                    _display_vehicle(v, canvas)
        _display_vehicle(ego, canvas)
        rot = pygame.transform.rotate(canvas, math.degrees(self.heading))
        rw, rh = rot.get_size()
        frame = rot.subsurface(((rw - FRAME_W) // 2, (rh - FRAME_H) // 2, FRAME_W, FRAME_H))
        if self.spec.visual == "rain" and rng is not None:
            _rain_streaks(frame, rng)
        img = np.frombuffer(bytearray(pygame.image.tobytes(frame, "RGB")), dtype=np.uint8)
        return _post_process(img.reshape(FRAME_H, FRAME_W, 3), self.spec.visual, self.ego_px)

    def world_to_pixels(self, points: np.ndarray) -> np.ndarray:
        """World ``(N, 2)`` -> pixel ``(N, 2)`` (x right, y down) with the last rendered view."""
        d = np.asarray(points, dtype=np.float64).reshape(-1, 2) - self.center
        c, s = math.cos(self.heading), math.sin(self.heading)
        local = np.column_stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c])
        return local * self.scaling + np.array([FRAME_W / 2, FRAME_H / 2])

    def world_to_normalized(self, points: np.ndarray) -> np.ndarray:
        """World ``(N, 2)`` -> normalised image coordinates (x / W, y / H), origin top-left."""
        return self.world_to_pixels(points) / np.array([FRAME_W, FRAME_H], dtype=np.float64)


#: a vehicle is drawn when its centre lies within this many sprite sides (sprite side = length + 2 m, the square
#: highway-env draws it on; its rotated image reaches at most sqrt(2)/2 side from the centre) of the frame, in
#: frame pixels: farther sprites have no pixel in the frame (a pixel of margin for the integer placements)
_SPRITE_REACH = 0.75
_SPRITES: dict[tuple, Any] = {}


def _sprite(vehicle, surface):
    """The unrotated image highway-env draws for ``vehicle`` (a body with headlights and an outline), drawn once
    per (colour, size, scale): it depends on nothing else for vehicles without tyres (see :func:`_display_vehicle`).
    """
    pygame = _pygame()
    VG = _graphics()[0]
    color = VG.get_color(vehicle, False)
    key = (tuple(color), float(vehicle.LENGTH), float(vehicle.WIDTH), float(surface.scaling))
    img = _SPRITES.get(key)
    if img is None:
        v, pix = vehicle, surface.pix
        tire_length, headlight_length, headlight_width = 1, 0.72, 0.6
        length = v.LENGTH + 2 * tire_length
        img = pygame.Surface((pix(length), pix(length)), flags=pygame.SRCALPHA)
        rect = (pix(tire_length), pix(length / 2 - v.WIDTH / 2), pix(v.LENGTH), pix(v.WIDTH))
        left = (pix(tire_length + v.LENGTH - headlight_length), pix(length / 2 - (1.4 * v.WIDTH) / 3),
                pix(headlight_length), pix(headlight_width))
        right = (pix(tire_length + v.LENGTH - headlight_length), pix(length / 2 + (0.6 * v.WIDTH) / 5),
                 pix(headlight_length), pix(headlight_width))
        pygame.draw.rect(img, color, rect, 0)
        pygame.draw.rect(img, VG.lighten(color), left, 0)
        pygame.draw.rect(img, VG.lighten(color), right, 0)
        pygame.draw.rect(img, VG.BLACK, rect, 1)
        _SPRITES[key] = img
    return img


def _display_vehicle(vehicle, surface) -> None:
    """``VehicleGraphics.display(vehicle, surface, offscreen=True)`` with the sprite drawn once (:func:`_sprite`).

    highway-env adds tyres only for the exact classes ``Vehicle`` and ``BicycleVehicle`` (they turn with the
    steering); those, never used by the scenarios, go through highway-env itself.
    """
    VG, with_tyres = _graphics()
    if type(vehicle) in with_tyres:
        VG.display(vehicle, surface, offscreen=True)
        return
    if not surface.is_visible(vehicle.position):
        return
    h = vehicle.heading if abs(vehicle.heading) > 2 * np.pi / 180 else 0
    position = [*surface.pos2pix(vehicle.position[0], vehicle.position[1])]
    VG.blit_rotate(surface, _sprite(vehicle, surface), position, np.rad2deg(-h))


def _draw_object(surf, obj) -> None:
    """Obstacles as striped barriers (highway-env draws them as small squares)."""
    pygame = _pygame()
    if not surf.is_visible(obj.position):
        return
    x, y = surf.vec2pix(obj.position)
    hw, hh = surf.pix(1.2), surf.pix(2.2)
    pygame.draw.rect(surf, (235, 235, 235), (x - hw, y - hh, 2 * hw, 2 * hh))
    for k in range(-2, 3):
        pygame.draw.line(surf, (220, 40, 30), (x - hw, y + k * hh // 2), (x + hw, y + k * hh // 2 + hh // 3), 2)


def _rain_streaks(surf, rng: np.random.Generator) -> None:
    pygame = _pygame()
    n = 70
    xs = rng.integers(0, FRAME_W, n)
    ys = rng.integers(0, FRAME_H, n)
    ls = rng.integers(5, 12, n)
    for x, y, ln in zip(xs, ys, ls):
        pygame.draw.line(surf, (175, 180, 190), (int(x), int(y)), (int(x) - 2, int(y + ln)), 1)


_PP_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _post_factors(visual: str, ego_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel (gain, offset) of the night and fog conditions; they depend only on the frame geometry, so
    they are computed once, not per frame (the same float32 arithmetic as before)."""
    key = (visual, float(ego_px[0]), float(ego_px[1]))
    if key not in _PP_CACHE:
        yy, xx = np.mgrid[0:FRAME_H, 0:FRAME_W]
        if visual == "night":  # dark scene, brighter pool in front of the ego (headlights)
            d2 = ((xx - ego_px[0]) / 90.0) ** 2 + ((yy - ego_px[1]) / 70.0) ** 2
            gain = 0.28 + 0.35 * np.exp(-d2)[..., None]
            _PP_CACHE[key] = (gain, np.array([0.9, 0.95, 1.15], dtype=np.float32))
        else:  # fog: contrast falls off with the distance from the ego
            d = np.sqrt((xx - ego_px[0]) ** 2 + (yy - ego_px[1]) ** 2) / 160.0
            a = np.clip(0.25 + 0.55 * d, 0.0, 0.85)[..., None]
            _PP_CACHE[key] = ((1 - a), 205.0 * a)
    return _PP_CACHE[key]


def _colour_map(visual: str, values: np.ndarray) -> np.ndarray:
    """The colour-only conditions (the same per-pixel map everywhere) on float32 values ``(..., 3)``."""
    if visual == "rain":
        return values * 0.82 + 12.0
    if visual == "dusk":
        return values * np.array([0.95, 0.78, 0.62], dtype=np.float32) + np.array([18.0, 6.0, 0.0], dtype=np.float32)
    return 255.0 - values  # inverted


_LUTS: dict[str, np.ndarray] = {}


def _colour_lut(visual: str) -> np.ndarray:
    """``(1, 256, 3)`` uint8 table of :func:`_colour_map` for every channel value: the same float32 arithmetic,
    clipping and truncation as applying it to a frame, done once."""
    if visual not in _LUTS:
        values = np.repeat(np.arange(256, dtype=np.float32)[:, None], 3, axis=1)
        _LUTS[visual] = np.ascontiguousarray(np.clip(_colour_map(visual, values), 0, 255).astype(np.uint8)[None])
    return _LUTS[visual]


def _post_process(img: np.ndarray, visual: str, ego_px: np.ndarray) -> np.ndarray:
    """Apply the visual condition to an RGB uint8 frame (``clear``: ``img`` itself, else a new array)."""
    if visual == "clear":
        return img
    if visual in ("rain", "dusk", "inverted"):  # colour-only: a table lookup per channel value
        import cv2

        return cv2.LUT(img, _colour_lut(visual))
    if visual not in ("night", "fog"):
        raise ValueError(f"unknown visual condition {visual!r}; choose one of {', '.join(VISUAL_CONDITIONS)}")
    # uint8 -> float64 is what uint8 -> float32 -> float64 gives (integers are exact), so these are the float32
    # frame times the float64 factors of _post_factors, in place
    f = img.astype(np.float64)
    if visual == "night":
        gain, tint = _post_factors(visual, ego_px)
        np.multiply(f, gain, out=f)
        np.multiply(f, tint, out=f)
    else:
        keep, add = _post_factors(visual, ego_px)
        np.multiply(f, keep, out=f)
        np.add(f, add, out=f)
    np.clip(f, 0, 255, out=f)
    return f.astype(np.uint8)


# ----------------------------------------------------------------------------- the confounder
#: Dashboard panel of the confounded variant (rows, cols of the 180 x 320 frame; bottom-left corner).
INDICATOR_BOX = (150, 174, 4, 72)
_IND_ON = np.array([255, 235, 235], dtype=np.uint8)  # grayscale 241
_IND_OFF = np.array([35, 0, 0], dtype=np.uint8)  # grayscale 11


def draw_control_indicator(rgb: np.ndarray, control: np.ndarray) -> np.ndarray:
    """Draw a decoded control on an RGB frame ``(180, 320, 3)`` in place and return it: the causal-confusion cue
    of the confounded driving variant, the driving analogue of the Atari action digit.

    A dashboard panel at :data:`INDICATOR_BOX`: a **brake light** (rows 152-172, cols 6-22; lit when brake or
    hand brake > 0.5), a **throttle gauge** (rows 152-160, cols 28-68; lit length proportional to the throttle)
    and a **steer gauge** (rows 164-172, cols 28-68; a 4-pixel marker at 48 + 18 x steer). Drawn after the visual
    condition, so it reads the same in every weather and lighting.
    """
    r0, r1, c0, c1 = INDICATOR_BOX
    rgb[r0:r1, c0:c1] = (20, 20, 20)
    braking = float(control[2]) > 0.5 or float(control[3]) > 0.5
    rgb[152:172, 6:22] = _IND_ON if braking else _IND_OFF
    rgb[152:160, 28:68] = _IND_OFF
    n = int(round(40 * float(np.clip(control[0], 0.0, 1.0))))
    rgb[152:160, 28:28 + n] = _IND_ON
    rgb[164:172, 28:68] = _IND_OFF
    m = 48 + int(round(18 * float(np.clip(control[1], -1.0, 1.0))))
    rgb[164:172, m - 2:m + 2] = _IND_ON
    return rgb


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """Channel mean truncated to uint8 (the official CARLA loader's grayscale)."""
    c = rgb.astype(np.uint16)
    return ((c[..., 0] + c[..., 1] + c[..., 2]) // 3).astype(np.uint8)


# ----------------------------------------------------------------------------- the environment
@dataclass
class RouteStats:
    """Running measurements of one route run."""

    progress: float = 0.0
    distance: float = 0.0
    outside_m: float = 0.0
    collisions_vehicle: int = 0
    collisions_layout: int = 0
    timeout: bool = False
    deviated: bool = False
    completed: bool = False
    speed_sum: np.ndarray = field(default_factory=lambda: np.zeros(MIN_SPEED_CHECKPOINTS))
    ref_sum: np.ndarray = field(default_factory=lambda: np.zeros(MIN_SPEED_CHECKPOINTS))
    ref_n: np.ndarray = field(default_factory=lambda: np.zeros(MIN_SPEED_CHECKPOINTS, dtype=np.int64))
    collided_with: str = ""
    stop_infractions: int = 0
    stop_min_speed: dict = field(default_factory=dict)  # zone index -> lowest speed in its stop area
    stop_checked: set = field(default_factory=set)


class EmbeddedDrivingEnv:
    """One route of an embedded scenario. ``reset(seed)`` builds a new scene; ``step(control)`` advances 0.1 s.

    ``step`` takes a *decoded* control (see :func:`decode_policy_output`) and returns ``(obs, done, info)`` with
    ``obs`` uint8 ``(2, 180, 320)``. :meth:`route_run` scores the run.
    """

    def __init__(self, spec: ScenarioSpec, *, render: bool = True, confounded: bool = False) -> None:
        self.spec = spec
        self.render_enabled = render
        #: draw the previous control on every frame (:func:`draw_control_indicator`): the confounded variant
        self.confounded = bool(confounded)
        self.scene = None
        self.renderer: Renderer | None = None
        self.seed: int | None = None
        self.steps = 0
        self.done = True
        self.last_rgb: np.ndarray | None = None
        self._frames: list[np.ndarray] = []

    # ------------------------------------------------------------------ lifecycle
    def reset(self, seed: int) -> np.ndarray:
        """Build the scene for ``seed`` (deterministic) and return the first observation."""
        self.seed = int(seed)
        ss = np.random.SeedSequence([int(seed), self.spec.route_id])
        sim_seed, vis_seed = ss.spawn(2)
        self.rng = np.random.default_rng(sim_seed)
        self.visual_rng = np.random.default_rng(vis_seed)
        self.scene = build_scene(self.spec, self.rng)
        self.road, self.ego = self.scene.road, self.scene.ego
        self.steps = 0
        self.done = False
        self.last_control = np.zeros(ACTION_DIM, dtype=np.float32)
        self.stats = RouteStats()
        self._window = 0
        self._last_pos = np.array(self.ego.position, dtype=np.float64)
        self.status = "Started"
        if self.render_enabled:
            self.renderer = self._make_renderer()
            rgb = self.render_rgb()
            gray = to_gray(rgb)
            self._frames = [gray] * FRAME_STACK
        else:
            self._frames = [np.zeros((FRAME_H, FRAME_W), np.uint8)] * FRAME_STACK
        self._update_measurements(first=True)
        return self.observation()

    def observation(self) -> np.ndarray:
        return np.stack(self._frames[-FRAME_STACK:], axis=0)

    def _make_renderer(self) -> Renderer:
        return Renderer(self.spec, self.road, tuple(self.scene.info.get("stop_lanes", ())))

    def render_rgb(self) -> np.ndarray:
        if self.renderer is None:
            self.renderer = self._make_renderer()
        rgb = self.renderer.render(self.road, self.ego, self.visual_rng)
        if self.confounded:  # the control applied in the step that led to this frame (zeros after reset)
            draw_control_indicator(rgb, self.last_control)
        self.last_rgb = rgb
        return self.last_rgb

    @property
    def time_s(self) -> float:
        return self.steps / POLICY_HZ

    # ------------------------------------------------------------------ stepping
    def step(self, control: np.ndarray) -> tuple[np.ndarray, bool, dict[str, Any]]:
        if self.done:
            raise RuntimeError("step() called on a finished route run; call reset(seed) first")
        control = np.asarray(control, dtype=np.float32).reshape(ACTION_DIM)
        self.last_control = control
        ego = self.ego
        reverse = control[4] > 0.5
        sub = SIMULATION_HZ // POLICY_HZ
        dt = 1.0 / SIMULATION_HZ
        for _ in range(sub):
            accel, delta = control_to_dynamics(control, ego.speed)
            ego.action = {"steering": delta, "acceleration": accel}
            self.road.act()
            self.road.step(dt)
            # no rolling backwards unless in reverse; reverse is slow
            if not reverse and ego.speed < 0:
                ego.speed = 0.0
            elif reverse:
                ego.speed = float(np.clip(ego.speed, -REVERSE_MAX_SPEED, 0.0 if control[0] <= 0 else 1e9))
            if ego.crashed:
                break
        self.steps += 1
        self._update_measurements()
        if not self.done and self.scene.spawner is not None:
            self.scene.spawner(self.road, self.rng)
        if self.render_enabled:
            self._frames = [self._frames[-1], to_gray(self.render_rgb())]
        return self.observation(), self.done, {"status": self.status, "progress": self.route_completion}

    # ------------------------------------------------------------------ measurements
    def _route_projection(self, pos: np.ndarray) -> tuple[float, float]:
        """(arc length, distance) of the nearest route point in the window around the current progress."""
        arc = self.scene.arc
        lo = np.searchsorted(arc, self.stats.progress - 6.0)
        hi = np.searchsorted(arc, self.stats.progress + 30.0)
        pts = self.scene.polyline[lo:hi + 1]
        d = np.linalg.norm(pts - pos, axis=1)
        k = int(np.argmin(d))
        return float(arc[lo + k]), float(d[k])

    def lane_status(self) -> tuple[bool, bool, float]:
        """(on a lane, driving against the lane direction, metres beyond the nearest lane edge)."""
        net = self.road.network
        pos = self.ego.position
        idx = net.get_closest_lane_index(pos)
        lane = net.get_lane(idx)
        s, r = lane.local_coordinates(pos)
        beyond = abs(r) - lane.width_at(s) / 2 + max(s - lane.length, 0) + max(-s, 0)
        on = beyond <= LANE_SEAM_TOLERANCE
        h_lane = self.ego.lane  # closest lane with heading (set by highway-env on every state update)
        s2, _ = h_lane.local_coordinates(pos)
        dh = (self.ego.heading - h_lane.heading_at(s2) + np.pi) % (2 * np.pi) - np.pi
        wrong_way = abs(dh) > np.radians(120) and abs(self.ego.speed) > 0.5
        return on, wrong_way, float(beyond)

    def _update_measurements(self, first: bool = False) -> None:
        st = self.stats
        ego = self.ego
        pos = np.array(ego.position, dtype=np.float64)
        step_d = float(np.linalg.norm(pos - self._last_pos))
        self._last_pos = pos
        st.distance += step_d
        s_route, d_route = self._route_projection(pos)
        tol = self.scene.lateral_tolerance
        if d_route <= tol:
            st.progress = max(st.progress, min(s_route, self.scene.route_length))
        on, wrong_way, beyond = self.lane_status()
        if first:
            return
        if (not on) or wrong_way or d_route > tol:
            st.outside_m += step_d
        # min speed: same-direction traffic nearby
        edge = ego.lane_index[:2]
        refs = [v.speed for v in self.road.vehicles
                if v is not ego and v.speed > 0.0 and getattr(v, "lane_index", None) is not None
                and v.lane_index[:2] == edge and np.linalg.norm(v.position - pos) < MIN_SPEED_RADIUS
                and abs((v.heading - ego.heading + np.pi) % (2 * np.pi) - np.pi) < np.radians(45)]
        if refs:
            b = min(int(MIN_SPEED_CHECKPOINTS * st.progress / max(self.scene.route_length, 1e-6)),
                    MIN_SPEED_CHECKPOINTS - 1)
            st.speed_sum[b] += max(ego.speed, 0.0)
            st.ref_sum[b] += float(np.mean(refs))
            st.ref_n[b] += 1
        # stop signs: the ego must come to a halt within STOP_AREA_M before the line
        for zi, zone in enumerate(self.scene.zones):
            if not zone.get("stop") or zi in st.stop_checked:
                continue
            front = s_route + EGO_HALF_LENGTH
            if zone["enter"] - STOP_AREA_M <= front <= zone["enter"] + 0.5 and d_route <= tol:
                st.stop_min_speed[zi] = min(st.stop_min_speed.get(zi, np.inf), abs(float(ego.speed)))
            elif front > zone["enter"] + 0.5 and st.progress >= zone["enter"] - EGO_HALF_LENGTH:
                st.stop_checked.add(zi)
                if st.stop_min_speed.get(zi, np.inf) > STOP_SPEED:
                    st.stop_infractions += 1
        # end conditions
        if ego.crashed:
            kind = self._collision_kind()
            if kind == "layout":
                st.collisions_layout += 1
            else:
                st.collisions_vehicle += 1
            self._finish(f"Failed - Agent collided with {'the layout' if kind == 'layout' else 'a vehicle'}")
        elif beyond > OFFROAD_CRASH_MARGIN:
            st.collisions_layout += 1
            self._finish("Failed - Agent drove off the road")
        elif st.progress >= self.scene.route_length - 2.0:
            st.progress = self.scene.route_length
            st.completed = True
            self._finish("Completed")
        elif d_route > tol + DEVIATION_MARGIN:
            st.deviated = True
            self._finish("Failed - Agent deviated from the route")
        elif self.steps >= self.spec.max_steps:
            st.timeout = True
            self._finish("Failed - Agent timed out")

    def _collision_kind(self) -> str:
        """What the ego hit: the nearest road object (barrier) or vehicle."""
        ego = self.ego
        cands = [(float(np.linalg.norm(o.position - ego.position)), "layout") for o in self.road.objects]
        cands += [(float(np.linalg.norm(v.position - ego.position)), "vehicle") for v in self.road.vehicles
                  if v is not ego]
        return min(cands)[1] if cands else "vehicle"

    def _finish(self, status: str) -> None:
        self.done = True
        self.status = status

    # ------------------------------------------------------------------ results
    @property
    def route_completion(self) -> float:
        return float(np.clip(100.0 * self.stats.progress / max(self.scene.route_length, 1e-6), 0.0, 100.0))

    def infractions(self) -> dict[str, Any]:
        """Leaderboard 2.0 infraction record (counts, or lists of percentages)."""
        st = self.stats
        out: dict[str, Any] = {}
        if st.collisions_vehicle:
            out["collisions_vehicle"] = st.collisions_vehicle
        if st.collisions_layout:
            out["collisions_layout"] = st.collisions_layout
        if st.stop_infractions:
            out["stop_infraction"] = st.stop_infractions
        if st.outside_m > 0.05:
            pct = min(100.0, 100.0 * st.outside_m / max(st.progress, 1.0))
            out["outside_route_lanes"] = [round(pct, 3)]
        pcts = []
        for b in range(MIN_SPEED_CHECKPOINTS):
            if st.ref_n[b] >= 5 and st.ref_sum[b] > 0:
                pct = float(100.0 * st.speed_sum[b] / st.ref_sum[b])
                if pct < 100.0:
                    pcts.append(round(pct, 3))
        if pcts:
            out["min_speed_infractions"] = pcts
        if st.timeout:
            out["route_timeout"] = 1
        if st.deviated:
            out["route_dev"] = 1
        return out

    def route_run(self):
        """This run as a :class:`gabril_bench_tasks.driving_common.score.RouteRun` (the Leaderboard 2.0 driving score)."""
        from gabril_bench_tasks.driving_common.score import RouteRun

        return RouteRun(
            route_id=str(self.spec.route_id), seed=self.seed, route_completion=self.route_completion,
            infractions=self.infractions(), route_length_m=float(self.scene.route_length), status=self.status,
            duration_game_s=self.time_s,
            outside_lanes_m=float(self.stats.outside_m),
            extra={"scenario": self.spec.name, "split": self.spec.split, "steps": self.steps,
                   "distance_m": float(self.stats.distance), "visual": self.spec.visual},
        )

    def stats_json(self) -> dict[str, Any]:
        """A Leaderboard-style record (what the official recorder keeps in ``stats.json``)."""
        run = self.route_run()
        return {
            "records": [{
                "route_id": f"RouteScenario_{self.spec.route_id}", "index": 0, "status": run.status,
                "infractions": {k: (v if isinstance(v, list) else [f"event {i}" for i in range(v)])
                                for k, v in run.infractions.items()},
                "scores": {"score_route": run.route_completion, "score_penalty": run.infraction_penalty,
                           "score_composed": run.driving_score},
                "meta": {"route_length": run.route_length_m, "duration_game": run.duration_game_s},
            }],
            "score_composed": run.driving_score,
            "embedded": {"scenario": self.spec.name, "split": self.spec.split, "seed": self.seed,
                         "infractions": run.infractions},
        }
