"""Gaze variants: the same demonstrations with only their gaze changed (does the gaze's content matter?).

A gaze variant rewrites a demonstration set's gaze coordinates before anything is built from them, so the
frames, actions, split, confounder and every other byte of a cell stay those of the plain task; only the
gaze masks (and a gaze predictor trained on them) differ. Two kinds:

* ``shift:K`` (K a non-zero integer): step t carries the gaze recorded at step t+K of the same episode. K > 0
  looks ahead in time (where the expert will look), K < 0 lags behind. Steps whose t+K falls outside the
  episode have no gaze (marked invalid, as a blink is).
* ``off-digit[:M]``: gaze that falls on the confounder digit's box, widened by M pixels (default 15, the
  Atari mask's sigma), is pushed straight out of that region to its nearest edge inside the frame; gaze
  elsewhere is untouched. No gaze point then lies within M pixels of the digit, though the masks' wide
  Gaussians and their memory of earlier frames still reach into it. The gaze was recorded on frames without
  the digit, so this separates "gaze away from the digit" from "gaze on the right things".

Task options carry a variant as text (``gaze_variant: "shift:+8"``); :func:`parse_gaze_variant` checks it.
Guide: docs/tasks.md, gaze variants.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gabril_bench.data.demos import DemoSet
from gabril_bench.errors import ConfigError

SHIFT = "shift"
OFF_DIGIT = "off-digit"
KINDS = (SHIFT, OFF_DIGIT)
#: Pixels the digit's box is widened by in ``off-digit`` when no margin is given: the Atari mask's sigma.
DEFAULT_MARGIN_PX = 15
FRAME_PX = 84  # the Atari frame side (the confounder's glyphs are 84 x 84)

_FORMS = "'shift:K' (K a non-zero integer, e.g. shift:+8 or shift:-4) or 'off-digit' / 'off-digit:M' (M pixels >= 0)"


@dataclass(frozen=True)
class GazeVariant:
    """One gaze rewrite: ``kind`` is ``shift`` (``amount`` steps) or ``off-digit`` (``amount`` pixels)."""

    kind: str
    amount: int

    @property
    def text(self) -> str:
        """The canonical option text (what cell identities carry)."""
        if self.kind == SHIFT:
            return f"{SHIFT}:{self.amount:+d}"
        return f"{OFF_DIGIT}:{self.amount}"

    @property
    def id_part(self) -> str:
        """The part of a task id that names it: ``shiftgaze+8``, ``offdigitgaze``, ``offdigitgaze30`` (not
        ``gaze...``, which the gaze-fraction tasks' glob ``<Game>-<variant>-gaze*`` selects)."""
        if self.kind == SHIFT:
            return f"shiftgaze{self.amount:+d}"
        return "offdigitgaze" + ("" if self.amount == DEFAULT_MARGIN_PX else str(self.amount))


def parse_gaze_variant(text: object) -> GazeVariant:
    """Read a variant from its option text; a malformed one raises :class:`ConfigError` naming the forms."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"gaze_variant must be text: {_FORMS}; got {text!r}")
    kind, _, value = text.strip().partition(":")
    if kind == SHIFT:
        try:
            steps = int(value)
        except ValueError:
            raise ConfigError(f"gaze_variant {text!r}: the shift needs a whole number of steps; use {_FORMS}") from None
        if steps == 0:
            raise ConfigError(f"gaze_variant {text!r}: a shift of 0 is the plain task; drop the option instead")
        return GazeVariant(SHIFT, steps)
    if kind == OFF_DIGIT:
        if not value:
            return GazeVariant(OFF_DIGIT, DEFAULT_MARGIN_PX)
        try:
            margin = int(value)
        except ValueError:
            raise ConfigError(f"gaze_variant {text!r}: the margin needs a whole number of pixels; "
                              f"use {_FORMS}") from None
        if margin < 0:
            raise ConfigError(f"gaze_variant {text!r}: the margin must be >= 0 pixels")
        return GazeVariant(OFF_DIGIT, margin)
    raise ConfigError(f"gaze_variant {text!r}: unknown kind {kind!r}; use {_FORMS}")


def apply_gaze_variant(demo: DemoSet, variant: GazeVariant) -> DemoSet:
    """A copy of ``demo`` whose gaze is rewritten by ``variant`` (frames and actions shared, not copied)."""
    if variant.kind == SHIFT:
        xy, valid = shifted_gaze(demo.gaze_xy, demo.gaze_valid, demo.lengths, variant.amount)
    else:
        from gabril_bench.envs.confound import glyph_box

        xy, valid = pushed_off_box(demo.gaze_xy, demo.gaze_valid, glyph_box(), variant.amount), demo.gaze_valid
    return replace(demo, gaze_xy=xy, gaze_valid=valid, meta=dict(demo.meta, gaze_variant=variant.text))


def shifted_gaze(gaze_xy: np.ndarray, gaze_valid: np.ndarray, lengths: np.ndarray,
                 steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Per episode, step t takes the gaze of step t+``steps``; steps without such a partner get invalid gaze."""
    xy = np.zeros_like(gaze_xy)
    valid = np.zeros_like(gaze_valid)
    start = 0
    for n in np.asarray(lengths, dtype=np.int64):
        n = int(n)
        src = np.arange(n) + steps
        keep = (src >= 0) & (src < n)
        xy[start:start + n][keep] = gaze_xy[start + src[keep]]
        valid[start:start + n][keep] = gaze_valid[start + src[keep]]
        start += n
    return xy, valid


def pushed_off_box(gaze_xy: np.ndarray, gaze_valid: np.ndarray, box: tuple[int, int, int, int],
                   margin_px: int) -> np.ndarray:
    """Gaze inside ``box`` (rows r0:r1, cols c0:c1 of an 84-pixel frame) widened by ``margin_px`` moves to the
    nearest edge of the widened box that lies inside the frame; other gaze is returned unchanged."""
    r0, r1, c0, c1 = box
    top, bottom = (r0 - margin_px) / FRAME_PX, (r1 + margin_px) / FRAME_PX
    left, right = (c0 - margin_px) / FRAME_PX, (c1 + margin_px) / FRAME_PX
    xy = gaze_xy.astype(np.float32, copy=True)
    x, y = xy[:, 0], xy[:, 1]
    inside = gaze_valid & (x >= left) & (x < right) & (y >= top) & (y < bottom)
    # distance to each edge the gaze can leave through (an edge beyond the frame is no way out)
    exits = np.stack([
        np.where(top > 0, y - top, np.inf),
        np.where(bottom < 1, bottom - y, np.inf),
        np.where(left > 0, x - left, np.inf),
        np.where(right < 1, right - x, np.inf),
    ], axis=1)
    if inside.any() and np.isinf(exits[inside]).all(axis=1).any():
        raise ConfigError(f"off-digit margin {margin_px} px covers the whole frame; use a smaller margin")
    nearest = np.argmin(exits, axis=1)
    just = 1.0 / FRAME_PX / 2  # half a pixel beyond the edge, so the point is outside the widened box
    targets = (
        (nearest == 0, 1, max(top - just, 0.0)),
        (nearest == 1, 1, min(bottom + just, 1.0)),
        (nearest == 2, 0, max(left - just, 0.0)),
        (nearest == 3, 0, min(right + just, 1.0)),
    )
    for chosen, axis, value in targets:
        xy[inside & chosen, axis] = value
    return xy
