"""Evaluation figures drawn with OpenCV (no display, no matplotlib): panels with their title above
the image, colour bars with units under the colour-mapped maps, labelled rows.

Small images are enlarged by an integer factor (nearest neighbour, so every network pixel stays a
visible block) until they are at least :data:`MIN_HEIGHT` pixels tall: a 96x128 test image is
drawn at 192x256. Images are never shrunk.

* :func:`depth_figure`: RGB | predicted depth | ground-truth depth | absolute relative error;
* :func:`structure_figure`: the reliable planes and lines coloured by their deviation;
* :func:`labelled_rows`: strips stacked with a label column on the left (the demo's figures).

Example:
    >>> rgb = np.zeros((96, 128, 3), np.uint8)
    >>> depth = np.full((96, 128), 2.0)
    >>> strip = depth_figure(rgb, depth, depth, depth > 0)
    >>> strip.shape[0] > 2 * 96, strip.dtype
    (True, dtype('uint8'))
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

__all__ = ["MIN_HEIGHT", "colorbar", "colorize", "depth_figure", "enlarge", "hstack", "labelled_rows", "panel", "structure_figure",
           "write_png"]

#: images are enlarged by an integer factor to at least this height (pixels)
MIN_HEIGHT = 192
FONT = cv2.FONT_HERSHEY_SIMPLEX
#: font scales of titles and of tick labels (about 11 and 9 px capital height)
TITLE_SCALE, TICK_SCALE = 0.5, 0.4
WHITE, BLACK = (255, 255, 255), (0, 0, 0)
GAP = 6


def _text_size(text: str, scale: float) -> tuple[int, int]:
    (width, height), baseline = cv2.getTextSize(text, FONT, scale, 1)
    return width, height + baseline


def _put(image: np.ndarray, text: str, x: int, y: int, scale: float) -> None:
    """Black text with its top-left corner at (x, y)."""
    cv2.putText(image, text, (x, y + _text_size(text, scale)[1] - 3), FONT, scale, BLACK, 1, cv2.LINE_AA)


def _blank(height: int, width: int) -> np.ndarray:
    return np.full((height, width, 3), 255, np.uint8)


def colorize(values: np.ndarray, valid: np.ndarray, low: float, high: float, colormap: int) -> np.ndarray:
    """(H, W) floats -> (H, W, 3) uint8 RGB through an OpenCV colour map; invalid pixels black."""
    scaled = np.clip((np.nan_to_num(values) - low) / max(high - low, 1e-12), 0, 1)
    rgb = cv2.cvtColor(cv2.applyColorMap((scaled * 255).astype(np.uint8), colormap), cv2.COLOR_BGR2RGB)
    rgb[~valid] = 0
    return rgb


def enlarge(image: np.ndarray) -> np.ndarray:
    """``image`` enlarged by the smallest integer factor that makes it :data:`MIN_HEIGHT` tall."""
    factor = max(1, math.ceil(MIN_HEIGHT / image.shape[0]))
    if factor == 1:
        return np.ascontiguousarray(image)
    return cv2.resize(image, (image.shape[1] * factor, image.shape[0] * factor), interpolation=cv2.INTER_NEAREST)


def colorbar(width: int, low: float, high: float, colormap: int, label: str) -> np.ndarray:
    """A horizontal colour bar ``width`` pixels wide: the gradient, ticks at both ends and the
    middle, and ``label`` (the quantity and its unit) under it. (h, width, 3) uint8 RGB."""
    margin = 10
    strip = np.linspace(0.0, 1.0, width - 2 * margin)[None].repeat(10, 0)
    gradient = colorize(strip, np.ones_like(strip, bool), 0.0, 1.0, colormap)
    tick_h = _text_size("0", TICK_SCALE)[1]
    bar = _blank(4 + 10 + 3 + tick_h + 2 + _text_size(label, TICK_SCALE)[1] + 2, width)
    bar[4:14, margin : width - margin] = gradient
    for fraction in (0.0, 0.5, 1.0):
        x = margin + round(fraction * (width - 2 * margin - 1))
        bar[14:17, x] = BLACK
        text = f"{low + fraction * (high - low):.3g}"
        text_w = _text_size(text, TICK_SCALE)[0]
        _put(bar, text, int(np.clip(x - text_w / 2, 0, width - text_w)), 17, TICK_SCALE)
    label_w = _text_size(label, TICK_SCALE)[0]
    _put(bar, label, max(0, (width - label_w) // 2), 17 + tick_h + 2, TICK_SCALE)
    return bar


def panel(image: np.ndarray, title: str, bar: tuple[float, float, int, str] | None = None) -> np.ndarray:
    """One enlarged image with ``title`` in a bar above it and, given ``bar = (low, high, colormap,
    label)``, a :func:`colorbar` under it."""
    image = enlarge(image)
    width = image.shape[1]
    head = _blank(_text_size(title, TITLE_SCALE)[1] + 8, width)
    _put(head, title, 4, 4, TITLE_SCALE)
    parts = [head, image]
    if bar is not None:
        parts.append(colorbar(width, *bar))
    return np.concatenate(parts, axis=0)


def hstack(panels: list[np.ndarray]) -> np.ndarray:
    """Panels side by side with white gaps, padded at the bottom to the tallest."""
    height = max(p.shape[0] for p in panels)
    columns = []
    for i, p in enumerate(panels):
        if i:
            columns.append(_blank(height, GAP))
        columns.append(np.concatenate([p, _blank(height - p.shape[0], p.shape[1])], axis=0))
    return np.concatenate(columns, axis=1)


def labelled_rows(rows: list[np.ndarray], labels: list[list[str]]) -> np.ndarray:
    """Strips stacked top to bottom, each with its label lines (e.g. method, image) on its left."""
    label_w = 8 + max(_text_size(line, TITLE_SCALE)[0] for lines in labels for line in lines)
    width = max(r.shape[1] for r in rows)
    out = []
    for strip, lines in zip(rows, labels):
        column = _blank(strip.shape[0], label_w)
        line_h = _text_size("Ag", TITLE_SCALE)[1] + 4
        top = max(0, (strip.shape[0] - line_h * len(lines)) // 2)
        for i, line in enumerate(lines):
            _put(column, line, 4, top + i * line_h, TITLE_SCALE)
        row = np.concatenate([column, strip, _blank(strip.shape[0], width - strip.shape[1])], axis=1)
        out += [row, _blank(GAP, row.shape[1])]
    return np.concatenate(out[:-1], axis=0)


def depth_figure(rgb: np.ndarray, pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """RGB | predicted depth | ground-truth depth | absolute relative error, one strip.

    Args:
        rgb: (H, W, 3) uint8.
        pred: (H, W) scaled, clamped predicted depth (metres).
        gt: (H, W) ground-truth depth, 0 = invalid.
        valid: (H, W) bool, the scored pixels.

    Returns:
        uint8 RGB strip of the four panels, each enlarged (:func:`enlarge`) and titled, the three
        maps with colour bars. Both depth panels share one scale (the 2nd-98th percentile of the
        valid ground truth, metres); the error panel maps |d - d*| / d* from 0 to 0.5. Unscored
        pixels are black.
    """
    if valid.any():
        low, high = (float(v) for v in np.percentile(gt[valid], [2, 98]))
    else:
        low, high = 0.0, 1.0
    error = np.where(valid, np.abs(pred - gt) / np.maximum(gt, 1e-6), 0.0)
    depth_bar = (low, high, cv2.COLORMAP_TURBO, "depth (m)")
    return hstack([
        panel(rgb, "RGB"),
        panel(colorize(pred, np.ones_like(valid), low, high, cv2.COLORMAP_TURBO), "prediction",
              depth_bar),
        panel(colorize(gt, gt > 0, low, high, cv2.COLORMAP_TURBO), "ground truth", depth_bar),
        panel(colorize(error, valid, 0.0, 0.5, cv2.COLORMAP_INFERNO), "abs rel error",
              (0.0, 0.5, cv2.COLORMAP_INFERNO, "|d - d*| / d*")),
    ])


def structure_figure(rgb: np.ndarray, plane_dev: np.ndarray, line_dev: np.ndarray, max_dev: float = 0.1) -> np.ndarray:
    """Reliable planes and lines coloured by the prediction's deviation over a darkened grey image.

    Args:
        rgb: (H, W, 3) uint8.
        plane_dev: (H, W) per-pixel plane deviation in metres, NaN off reliable planes.
        line_dev: (H, W) per-pixel line deviation, NaN off reliable lines.
        max_dev: deviation mapped to the top of the colour scale (default 0.1 m).

    Returns:
        uint8 RGB strip: planes | lines, enlarged and titled, with colour bars in metres.
    """
    grey = np.repeat(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)[..., None] // 2, 3, axis=2)
    panels = []
    for values, title in ((plane_dev, "plane deviation (reliable planes)"), (line_dev, "line deviation (reliable lines)")):
        on = np.isfinite(values)
        image = grey.copy()
        image[on] = colorize(values, on, 0.0, max_dev, cv2.COLORMAP_TURBO)[on]
        panels.append(panel(image, title, (0.0, max_dev, cv2.COLORMAP_TURBO, "deviation (m)")))
    return hstack(panels)


def write_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 RGB image as PNG (creating the folder)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"cannot write {path}")
    return path
