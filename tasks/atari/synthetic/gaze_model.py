"""A synthetic eye tracker: human-like gaze computed from the game itself (no hand labels per game).

Two saliency sources, both at the 84x84 resolution of the recorded frames:

* **Controllable object** (:func:`probe_controllable`): from the current emulator state, hold each of a few
  different actions for ``probe_steps`` agent steps on the cloned emulator and compare the resulting screens.
  Pixels that differ between actions are what the player controls (its sprite, its shots, a scrolling view);
  the largest connected blob's centroid is the player's position. The emulator is restored afterwards.
* **Moving objects**: the absolute difference between consecutive recorded frames, split into connected blobs
  (threats, targets, the ball ...).

:class:`GazeModel` turns them into a gaze trace with the structure of real eye-tracking data at ~15 samples/s:

* **Fixations** with a log-normal dwell time (median ~280 ms, i.e. ~4 samples at 15 Hz, clipped to 2-8
  samples). A fixation picks a target: the controllable object (probability ``p_self``), a moving blob (chosen
  with probability proportional to sqrt(size) times a Gaussian of its distance to the player, so nearby
  threats and targets win), or, rarely, a static high-contrast spot of the screen.
* **Smooth pursuit** while fixating a moving target (gain ``pursuit_gain`` per sample).
* **Saccades**: a jump to the next target within one sample (real saccades last 20-60 ms, less than a sample);
  with probability ``p_mid_saccade`` one sample catches the eye in flight.
* **Tracker noise**: Gaussian per sample (``noise_sd``) plus a per-fixation offset (``offset_sd``).
* **Blinks / lost samples**: runs of 2-4 missing samples starting with probability ``blink_start`` per sample
  (~3% of samples missing).

The inputs are the normal frames (and the emulator), so gaze can never depend on a confounder digit, which is
drawn on frames later, at load time.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["GazeConfig", "GazeModel", "GazeSample", "probe_controllable", "blobs"]

FRAME = 84


@dataclass(frozen=True)
class GazeConfig:
    """Parameters of the synthetic gaze model (documented in docs/synthetic-data.md)."""

    sample_rate_hz: float = 15.0  # agent steps per second the "player" saw (official: 10-20 FPS)
    dwell_median_ms: float = 280.0  # fixation duration, log-normal
    dwell_log_sd: float = 0.35
    dwell_min: int = 2  # samples
    dwell_max: int = 8
    p_self: float = 0.5  # fixation target probabilities (renormalised over the available kinds)
    p_object: float = 0.42
    p_scene: float = 0.08
    proximity_sd: float = 0.25  # normalised units; moving blobs near the player are preferred
    pursuit_gain: float = 0.7  # fraction of the gap to a moving target closed per sample
    track_radius: float = 0.12  # a tracked blob must stay within this distance to be followed
    p_mid_saccade: float = 0.15
    noise_sd: float = 0.015  # per-sample Gaussian tracker noise (~0.5-1 deg), normalised units
    offset_sd: float = 0.008  # per-fixation systematic offset
    blink_start: float = 0.01  # per sample
    blink_min: int = 2
    blink_max: int = 4
    motion_threshold: int = 12  # grey levels, frame difference
    control_threshold: int = 12  # grey levels, counterfactual difference
    min_blob: int = 2  # pixels at 84x84
    control_merge: int = 2  # dilation (pixels) joining the pieces of the controllable object's difference map
    motion_merge: int = 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def dwell_steps(self, rng: np.random.Generator) -> int:
        ms = self.dwell_median_ms * float(np.exp(self.dwell_log_sd * rng.standard_normal()))
        steps = int(round(ms * self.sample_rate_hz / 1000.0))
        return int(min(max(steps, self.dwell_min), self.dwell_max))


@dataclass
class GazeSample:
    """One gaze sample: normalised (x, y) (x horizontal, origin top-left) and whether it is valid."""

    x: float
    y: float
    valid: bool
    fixation: int  # running fixation id (for dwell statistics)
    kind: int  # 0 = self, 1 = moving object, 2 = scene
    control_xy: tuple[float, float] | None  # controllable object's centroid, if identified


# ------------------------------------------------------------------------------------ saliency
def _to_84(gray: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.resize(gray, (FRAME, FRAME), interpolation=cv2.INTER_AREA)


def blobs(mask: np.ndarray, weight: np.ndarray | None = None, min_size: int = 2, merge: int = 0
          ) -> list[tuple[float, float, int]]:
    """Connected components of a boolean (84, 84) mask: ``[(x, y, size), ...]`` in normalised coordinates.

    ``merge`` > 0 dilates the mask that many pixels before labelling, so pieces closer than ~2*merge pixels
    (the two edges of a sprite that moved) form one blob; centroids and sizes use the undilated pixels.
    """
    from scipy import ndimage

    if merge > 0:
        grown = ndimage.binary_dilation(mask, iterations=int(merge))
        labels, n = ndimage.label(grown)
        labels = labels * mask
    else:
        labels, n = ndimage.label(mask)
    if n == 0:
        return []
    idx = np.arange(1, n + 1)
    sizes = ndimage.sum_labels(np.ones(labels.shape), labels, idx)
    w = np.ones(mask.shape) if weight is None else weight
    cents = ndimage.center_of_mass(w * mask, labels, idx)
    h, wd = mask.shape
    out = []
    for (cy, cx), s in zip(cents, sizes):
        if s >= min_size and np.isfinite(cx):
            out.append(((cx + 0.5) / wd, (cy + 0.5) / h, int(s)))
    return out


def probe_controllable(ale: Any, action_set: Any, actions: list[int], *, steps: tuple[int, ...] = (1, 3),
                       frame_skip: int = 4, threshold: int = 12, tree: Any = None) -> np.ndarray:
    """Per-pixel range (84x84 uint8) over the screens reached by holding each of ``actions``.

    Tries the hold lengths in ``steps`` (agent steps) in order and returns the first map with a pixel above
    ``threshold``: one step keeps the differences next to the object's current position; longer holds catch
    games that react to input late. Each screen is the max of the last two raw grey frames (as the recorded
    observations are, which also removes sprite flicker). The emulator is restored to its state on entry.

    ``tree``: the expert's :class:`~gabril_bench_tasks.atari.synthetic.rollout_tree.RolloutTree` on the same ``ale`` (and
    action set), to share the held steps with the planner's rollouts (the planner's per-action candidates start
    with the same holds); the map is the same with or without it.
    """
    if (tree is not None and tree.frame_skip == frame_skip >= 2 and all(int(h) >= 1 for h in steps)
            and tree.ale is ale and tree.action_set == list(action_set)):
        return _probe_on_tree(tree, actions, steps, threshold)
    root = ale.cloneState()
    rng_map = np.zeros((FRAME, FRAME), np.uint8)
    try:
        for hold in steps:
            lo = hi = None
            n = int(hold) * frame_skip
            for a in actions:
                ale.restoreState(root)
                A = action_set[a]
                prev = None
                for i in range(n):
                    ale.act(A)
                    if i == n - 2:
                        prev = ale.getScreenGrayscale()
                scr = ale.getScreenGrayscale()
                if prev is not None:
                    scr = np.maximum(scr, prev)
                lo, hi = _widen(lo, hi, _to_84(scr))
            rng_map = (hi - lo).astype(np.uint8)
            if (rng_map > threshold).any():
                break
    finally:
        ale.restoreState(root)
    return rng_map


def _widen(lo: np.ndarray | None, hi: np.ndarray | None, scr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel min and max so far, extended by the screen ``scr`` (in place after the first)."""
    if lo is None or hi is None:
        return scr.copy(), scr.copy()
    np.minimum(lo, scr, out=lo)
    np.maximum(hi, scr, out=hi)
    return lo, hi


def _probe_on_tree(tree: Any, actions: list[int], steps: tuple[int, ...], threshold: int) -> np.ndarray:
    """:func:`probe_controllable` reading (and adding) the held steps on the planner's tree."""
    root = tree.sync()
    rng_map = np.zeros((FRAME, FRAME), np.uint8)
    try:
        for hold in steps:
            lo = hi = None
            for a in actions:
                node = parent = root
                for k in range(int(hold)):
                    parent = node
                    node = tree.step(parent, int(a), screen=k == int(hold) - 1)
                lo, hi = _widen(lo, hi, _to_84(parent.screens[int(a)]))
            rng_map = (hi - lo).astype(np.uint8)
            if (rng_map > threshold).any():
                break
    finally:
        tree.restore_root()
    return rng_map


def _contrast(frame: np.ndarray) -> np.ndarray:
    f = frame.astype(np.int16)
    gx = np.abs(np.diff(f, axis=1, prepend=f[:, :1]))
    gy = np.abs(np.diff(f, axis=0, prepend=f[:1, :]))
    return (gx + gy).astype(np.float64)


# ------------------------------------------------------------------------------------ the model
class GazeModel:
    """Stateful gaze generator; call :meth:`reset` per episode and :meth:`step` once per recorded frame."""

    SELF, OBJECT, SCENE = 0, 1, 2

    def __init__(self, config: GazeConfig | None = None, seed: int = 0) -> None:
        self.cfg = config or GazeConfig()
        self.rng = np.random.default_rng(seed)
        self.reset()

    def reset(self) -> None:
        self.pos = np.array([0.5, 0.5])
        self.target = np.array([0.5, 0.5])
        self.kind = self.SCENE
        self.dwell_left = 0
        self.fixation = -1
        self.offset = np.zeros(2)
        self.blink_left = 0
        self.last_control: np.ndarray | None = None

    # -------------------------------------------------------------- target choice
    def _choose(self, control: np.ndarray | None, objects: list[tuple[float, float, int]],
                frame: np.ndarray) -> tuple[int, np.ndarray]:
        cfg, rng = self.cfg, self.rng
        p = np.array([cfg.p_self if control is not None else 0.0,
                      cfg.p_object if objects else 0.0, cfg.p_scene])
        kind = int(rng.choice(3, p=p / p.sum()))
        if kind == self.SELF:
            return kind, control.copy()
        if kind == self.OBJECT:
            xy = np.array([(o[0], o[1]) for o in objects])
            w = np.sqrt(np.array([o[2] for o in objects], dtype=np.float64))
            ref = control if control is not None else self.pos
            d2 = ((xy - ref) ** 2).sum(axis=1)
            w = w * np.exp(-d2 / (2 * cfg.proximity_sd ** 2)) + 1e-12
            return kind, xy[int(rng.choice(len(xy), p=w / w.sum()))].copy()
        c = _contrast(frame).ravel() + 1e-6
        i = int(rng.choice(c.size, p=c / c.sum()))
        return kind, np.array([(i % FRAME + 0.5) / FRAME, (i // FRAME + 0.5) / FRAME])

    def _track(self, control: np.ndarray | None, objects: list[tuple[float, float, int]]) -> None:
        """Smooth pursuit: move the target with the object being fixated."""
        if self.kind == self.SELF and control is not None:
            self.target = control.copy()
        elif self.kind == self.OBJECT and objects:
            xy = np.array([(o[0], o[1]) for o in objects])
            d = np.sqrt(((xy - self.target) ** 2).sum(axis=1))
            j = int(d.argmin())
            if d[j] < self.cfg.track_radius:
                self.target = xy[j].copy()

    # -------------------------------------------------------------- one sample
    def step(self, frame: np.ndarray, prev_frame: np.ndarray | None, control_map: np.ndarray | None
             ) -> GazeSample:
        """Gaze while ``frame`` (84x84 uint8, the recorded observation) is on screen.

        Args:
            frame: the current observation.
            prev_frame: the previous observation (None at the episode start).
            control_map: :func:`probe_controllable` output for the current state, or None.
        """
        cfg, rng = self.cfg, self.rng
        control = None
        if control_map is not None:
            found = blobs(control_map > cfg.control_threshold, control_map.astype(np.float64), cfg.min_blob,
                          merge=cfg.control_merge)
            if found:
                big = max(found, key=lambda b: b[2])
                control = np.array(big[:2])
        if control is None and self.last_control is not None:
            control = self.last_control  # brief loss of control (death animation ...): keep the last estimate
        self.last_control = control
        objects: list[tuple[float, float, int]] = []
        if prev_frame is not None:
            diff = np.abs(frame.astype(np.int16) - prev_frame.astype(np.int16))
            objects = blobs(diff > cfg.motion_threshold, diff.astype(np.float64), cfg.min_blob,
                            merge=cfg.motion_merge)

        if self.dwell_left <= 0:
            old = self.pos.copy()
            self.kind, self.target = self._choose(control, objects, frame)
            self.dwell_left = cfg.dwell_steps(rng)
            self.fixation += 1
            self.offset = rng.normal(0.0, cfg.offset_sd, 2)
            if self.fixation > 0 and rng.random() < cfg.p_mid_saccade:
                self.pos = old + rng.uniform(0.3, 0.8) * (self.target - old)  # caught mid-flight
            else:
                self.pos = self.target.copy()
        else:
            self._track(control, objects)
            self.pos = self.pos + cfg.pursuit_gain * (self.target - self.pos)
        self.dwell_left -= 1

        if self.blink_left > 0:  # inside a blink
            self.blink_left -= 1
            valid = False
        elif rng.random() < cfg.blink_start:  # a blink starts: this and the next few samples are missing
            self.blink_left = int(rng.integers(cfg.blink_min, cfg.blink_max + 1)) - 1
            valid = False
        else:
            valid = True
        xy = np.clip(self.pos + self.offset + rng.normal(0.0, cfg.noise_sd, 2), 0.0, 1.0)
        ctrl = None if control is None else (float(control[0]), float(control[1]))
        return GazeSample(float(xy[0]), float(xy[1]), bool(valid), self.fixation, self.kind, ctrl)
