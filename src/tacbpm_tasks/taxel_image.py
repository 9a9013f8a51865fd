"""Pictures of the taxel grids: per pad a pressure heat map and its net shear as an arrow.

One picture serves the three places grids are seen: beside each world in ``tacbpm-play --video``, in the
viewer's image panel, and as ``foxglove.RawImage`` messages in rollout recordings. Each pad's grid
(:class:`~tacbpm_tasks.config.TaxelCfg`: ``rows`` along the finger, ``cols`` across it) is drawn with row 0 at
the top and column 0 on the left, one ``cell`` × ``cell`` square per taxel, its colour the taxel's pressure on
matplotlib's ``inferno`` scale from 0 to :data:`PRESSURE_FULL_N` (clipped above). The pad's shear (the sum of
its taxels' tangential forces, along the rows and columns) is a cyan arrow from the pressure centroid whose
length is half the grid's height at :data:`SHEAR_FULL_N` (clipped above); pads without load show a dark grid
and no arrow. The scale is stated under the grids.
"""

from __future__ import annotations

import numpy as np

PRESSURE_FULL_N = 0.5
"""Pressure [N per taxel] at the top of the colour scale."""
SHEAR_FULL_N = 1.0
"""A pad's net shear [N] whose arrow is half the grid's height."""
SHEAR_RGB = (40, 230, 255)
"""Colour of the shear arrows."""
PAD_LETTERS = ("T", "I", "M", "R", "L")
LABEL_PX = 12
"""Height of the pad letter under each grid."""
LEGEND_PX = 30
"""Height of the scale legend under the grids."""


def cell_size(rows: int, pads: int, height: int, columns: int) -> int:
    """The largest taxel square [px] (2 at least) for ``pads`` grids of ``rows``, ``columns`` a line, in ``height``."""
    lines = -(-pads // columns)
    return max(2, (height - LEGEND_PX - lines * LABEL_PX) // max(1, lines * rows))


def taxel_panel(grids: np.ndarray, *, cell: int = 6, columns: int = 5) -> np.ndarray:
    """The picture of one world's grids, (H, W, 3) uint8 (see the module docstring).

    Args:
        grids: (pads, rows, cols, 3) [N]: pressure, shear along the rows, shear along the columns.
        cell: Side of a taxel's square [px].
        columns: Grids per line, thumb first (2 beside a video frame, 5 in the viewer's panel).

    Raises:
        ValueError: If ``grids`` is not (pads, rows, cols, 3).
    """
    from matplotlib import colormaps
    from PIL import Image, ImageDraw

    grids = np.asarray(grids, dtype=np.float32)
    if grids.ndim != 4 or grids.shape[-1] != 3:
        raise ValueError(f"taxel grids are (pads, rows, cols, 3), got shape {grids.shape}")
    pads, rows, cols, _ = grids.shape
    tile_w, tile_h, gap, legend_w = cols * cell, rows * cell + LABEL_PX, 6, 112
    columns = max(1, min(columns, pads))
    width = max(columns * (tile_w + gap), legend_w) + 4
    height = -(-pads // columns) * tile_h + LEGEND_PX
    pressure = np.nan_to_num(grids[..., 0]).clip(0.0, None)
    rgb = (colormaps["inferno"](np.clip(pressure / PRESSURE_FULL_N, 0.0, 1.0))[..., :3] * 255).astype(np.uint8)
    img = Image.new("RGB", (width, height), (24, 24, 28))
    draw = ImageDraw.Draw(img)
    for p in range(pads):
        x0, y0 = 4 + (p % columns) * (tile_w + gap), (p // columns) * tile_h
        tile = Image.fromarray(rgb[p]).resize((tile_w, rows * cell), Image.NEAREST)
        img.paste(tile, (x0, y0))
        letter = PAD_LETTERS[p] if p < len(PAD_LETTERS) else str(p)
        draw.text((x0 + tile_w // 2 - 3, y0 + rows * cell), letter, fill=(230, 230, 230))
        _shear_arrow(draw, grids[p], pressure[p], x0, y0, cell)
    bar_y = height - LEGEND_PX + 4
    bar = (colormaps["inferno"](np.linspace(0.0, 1.0, 64))[None, :, :3] * 255).astype(np.uint8)
    img.paste(Image.fromarray(bar).resize((legend_w - 8, 5)), (4, bar_y))
    draw.text((4, bar_y + 6), f"0-{PRESSURE_FULL_N:g} N/taxel", fill=(220, 220, 220))
    draw.text((4, bar_y + 16), f"shear: half = {SHEAR_FULL_N:g} N", fill=SHEAR_RGB)
    return np.asarray(img)


def _shear_arrow(draw: object, grid: np.ndarray, pressure: np.ndarray, x0: int, y0: int, cell: int) -> None:
    """The pad's net shear from its pressure centroid (nothing when the pad carries no load)."""
    total = float(pressure.sum())
    shear = np.nan_to_num(grid[..., 1:]).sum((0, 1))  # (along rows, along columns)
    magnitude = float(np.linalg.norm(shear))
    if total <= 0.0 or magnitude <= 1e-6:
        return
    rows, cols = pressure.shape
    r = float((pressure.sum(1) * np.arange(rows)).sum() / total)
    c = float((pressure.sum(0) * np.arange(cols)).sum() / total)
    start = np.array([x0 + (c + 0.5) * cell, y0 + (r + 0.5) * cell])
    length = 0.5 * rows * cell * min(1.0, magnitude / SHEAR_FULL_N)
    direction = np.array([shear[1], shear[0]]) / magnitude  # image x = columns, image y = rows
    end = start + direction * length
    draw.line([tuple(start), tuple(end)], fill=SHEAR_RGB, width=2)
    side = np.array([-direction[1], direction[0]])
    head = max(3.0, 0.3 * length)
    for sign in (1.0, -1.0):
        draw.line([tuple(end), tuple(end - direction * head + sign * side * 0.5 * head)], fill=SHEAR_RGB, width=2)
