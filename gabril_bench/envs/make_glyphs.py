"""Render the confounder digit glyphs once: ``python -m gabril_bench.envs.make_glyphs``.

Writes ``gabril_bench/envs/glyphs/digits_84.npz`` with one 84x84 uint8 image per action id 0..17, which
:func:`gabril_bench.envs.confound.load_glyphs` loads at run time (so results never depend on the installed
Pillow or fonts).

The official code renders ``str(a)`` in white with ``arial.ttf`` at size 16 at (x=11, y=55) on a transparent
84x84 RGBA canvas and keeps ``red * alpha / 255`` (an anti-aliased white glyph). Arial is not free to ship, so we
render with **Liberation Sans Regular**, an open font designed to be metric-compatible with Arial (same advance
widths), with the same size, position and channel arithmetic. Fallbacks, in order: DejaVu Sans, Pillow's built-in
scalable default font. The font actually used is stored in the file's metadata.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

NUM_GLYPHS = 18  # the full Atari action set: ids 0..17
SIZE = 84
FONT_SIZE = 16
POSITION = (11, 55)  # (x, y) of the text anchor, as in the official code
DEFAULT_OUT = Path(__file__).resolve().parent / "glyphs" / "digits_84.npz"

FONT_CANDIDATES = (
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",  # Debian: fonts-liberation
    "/usr/share/fonts/truetype/liberation2/LiberationSans-Regular.ttf",  # Debian: fonts-liberation2
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",  # Fedora
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
)


def _find_font(path: str | None):
    from PIL import ImageFont

    for cand in ([path] if path else list(FONT_CANDIDATES)):
        if cand and Path(cand).is_file():
            return ImageFont.truetype(cand, FONT_SIZE), Path(cand).name
    if path:
        raise FileNotFoundError(f"font {path!r} not found")
    return ImageFont.load_default(size=FONT_SIZE), "pillow-load_default"


def render_glyphs(font_path: str | None = None) -> tuple[np.ndarray, dict]:
    """Render the 18 glyphs; returns ``(glyphs (18,84,84) uint8, metadata)``."""
    import PIL
    from PIL import Image, ImageDraw

    font, font_name = _find_font(font_path)
    out = np.zeros((NUM_GLYPHS, SIZE, SIZE), np.uint8)
    for a in range(NUM_GLYPHS):
        canvas = Image.new("RGBA", (SIZE, SIZE), (0, 0, 0, 0))
        ImageDraw.Draw(canvas).text(POSITION, str(a), fill=(255, 255, 255, 255), font=font)
        rgba = np.asarray(canvas).astype(np.float64)
        out[a] = np.clip(rgba[..., 0] * rgba[..., 3] / 255.0, 0, 255).astype(np.uint8)  # red * alpha / 255
    meta = {
        "font": font_name,
        "font_size": FONT_SIZE,
        "position_xy": list(POSITION),
        "pillow": PIL.__version__,
        "coverage_rows_cols": {str(a): _coverage(out[a]) for a in range(NUM_GLYPHS)},
        "official": "arial.ttf size 16 at (11,55); single digits rows 58-69 cols 11-19, two-digit cols 11-28",
    }
    return out, meta


def _coverage(g: np.ndarray) -> list[int]:
    rows = np.flatnonzero(g.any(axis=1))
    cols = np.flatnonzero(g.any(axis=0))
    return [int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--font", default=None, help="TrueType file to use instead of the default search")
    args = parser.parse_args(argv)
    glyphs, meta = render_glyphs(args.font)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, glyphs=glyphs, meta=np.array(json.dumps(meta)))
    cov = meta["coverage_rows_cols"]
    print(f"wrote {args.out} with font {meta['font']}; coverage (r0,r1,c0,c1): 0-9 "
          f"{[cov[str(a)] for a in range(10)]}; 10-17 {[cov[str(a)] for a in range(10, 18)]}")


if __name__ == "__main__":
    main()
