"""Indoor-looking pictures with known regions and edges, for checking the priors (tests, benchmarks).

``room_image(seed)`` renders a one-point-perspective room (ceiling, floor, back and side walls,
a window on the back wall, boxes on the floor): every surface flat-shaded with a linear gradient,
the floor with a low-frequency texture, sensor noise on top and a slight blur. It returns the image,
the surface id of every pixel and the 2-D segments of the room and box edges (the straight
boundaries between surfaces), so tests know what the priors should find.
"""

from __future__ import annotations

import cv2
import numpy as np


def _polygons(rng: np.random.Generator, height: int, width: int) -> list[np.ndarray]:
    """Surface polygons (float pixel corners), painted in order (later ones cover earlier)."""
    # ranges chosen so that the box never covers a room or window edge
    bx0, bx1 = rng.uniform(0.25, 0.35) * width, rng.uniform(0.65, 0.75) * width
    by0, by1 = rng.uniform(0.2, 0.3) * height, rng.uniform(0.55, 0.6) * height
    w, h = width - 1.0, height - 1.0
    back = [(bx0, by0), (bx1, by0), (bx1, by1), (bx0, by1)]
    ceiling = [(0, 0), (w, 0), (bx1, by0), (bx0, by0)]
    floor = [(0, h), (bx0, by1), (bx1, by1), (w, h)]
    left = [(0, 0), (bx0, by0), (bx0, by1), (0, h)]
    right = [(w, 0), (w, h), (bx1, by1), (bx1, by0)]
    wx0 = bx0 + rng.uniform(0.15, 0.3) * (bx1 - bx0)
    wx1 = wx0 + rng.uniform(0.25, 0.4) * (bx1 - bx0)
    wy0, wy1 = by0 + 0.15 * (by1 - by0), by0 + 0.55 * (by1 - by0)
    window = [(wx0, wy0), (wx1, wy0), (wx1, wy1), (wx0, wy1)]
    cx, half = rng.uniform(0.45, 0.55) * width, rng.uniform(0.05, 0.07) * width
    base, tall, depth = rng.uniform(0.86, 0.94) * height, rng.uniform(0.08, 0.14) * height, rng.uniform(0.03, 0.05) * height
    skew = 0.1 * ((bx0 + bx1) / 2 - cx)
    front = [(cx - half, base - tall), (cx + half, base - tall), (cx + half, base), (cx - half, base)]
    top = [(cx - half, base - tall), (cx + half, base - tall),
           (cx + half + skew, base - tall - depth), (cx - half + skew, base - tall - depth)]
    polys = [ceiling, floor, left, right, back, window, front, top]
    return [np.asarray(p, dtype=np.float64) for p in polys]


def room_image(seed: int = 0, height: int = 288, width: int = 384, noise: float = 2.0):
    """Render an indoor-looking RGB picture (one-point perspective room with a window and a box).

    Args:
        seed: random seed (geometry, colours, texture, noise).
        height, width: image size.
        noise: standard deviation of the Gaussian sensor noise, in 0..255 intensity units.

    Returns:
        rgb: (H, W, 3) uint8.
        surfaces: (H, W) int32 surface id 0..S-1 of every pixel (painter's order).
        edges: (E, 4) float64 x1, y1, x2, y2 of the straight surface boundaries longer than
            30 px (room shell, window, box; none of them is hidden by another surface).
    """
    rng = np.random.default_rng(seed)
    polys = _polygons(rng, height, width)
    surfaces = np.zeros((height, width), np.int32)
    shift = 4  # sub-pixel precision for fillPoly
    for index, poly in enumerate(polys):
        cv2.fillPoly(surfaces, [np.round(poly * (1 << shift)).astype(np.int32)], index, lineType=cv2.LINE_8, shift=shift)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    base = rng.uniform(60, 200, size=(len(polys), 3))
    gradient = rng.uniform(-40, 40, size=(len(polys), 2)) / np.array([width, height])
    shade = (gradient[surfaces, 0] * xx + gradient[surfaces, 1] * yy)[..., None]
    rgb = base[surfaces] + shade
    texture = cv2.resize(rng.normal(0, 12, size=(height // 16, width // 16, 3)), (width, height), interpolation=cv2.INTER_CUBIC)
    rgb += np.where((surfaces == 1)[..., None], texture, 0.0)
    rgb = cv2.GaussianBlur(rgb, (0, 0), 0.7) + rng.normal(0, noise, size=rgb.shape)
    sides = np.concatenate([np.concatenate([p, np.roll(p, -1, axis=0)], axis=1) for p in polys])
    # write every side with its lexicographically smaller endpoint first, then drop duplicates
    # (a boundary shared by two polygons) and sides on the image border or shorter than 30 px
    swap = (sides[:, 0] > sides[:, 2]) | ((sides[:, 0] == sides[:, 2]) & (sides[:, 1] > sides[:, 3]))
    sides[swap] = sides[swap][:, [2, 3, 0, 1]]
    _, first = np.unique(np.round(sides, 6), axis=0, return_index=True)
    sides = sides[np.sort(first)]
    border = ((sides[:, 0] == sides[:, 2]) & np.isin(sides[:, 0], [0, width - 1])) | (
        (sides[:, 1] == sides[:, 3]) & np.isin(sides[:, 1], [0, height - 1]))
    edges = sides[~border & (np.hypot(sides[:, 2] - sides[:, 0], sides[:, 3] - sides[:, 1]) > 30)]
    return np.clip(rgb, 0, 255).astype(np.uint8), surfaces, edges


def region_overlap(a: np.ndarray, b: np.ndarray) -> float:
    """How well the regions of ``a`` are matched in ``b`` (both (H, W) int, 0 = unlabelled).

    Returns the area-weighted mean, over the regions of ``a`` (ids > 0), of their best
    intersection-over-union with a region of ``b``; 1 when ``b`` has every region of ``a``.
    """
    na, nb = int(a.max()) + 1, int(b.max()) + 1
    joint = np.bincount((a.astype(np.int64) * nb + b).ravel(), minlength=na * nb).reshape(na, nb)[1:, 1:]
    area_a, area_b = np.bincount(a.ravel(), minlength=na)[1:], np.bincount(b.ravel(), minlength=nb)[1:]
    iou = joint / np.maximum(area_a[:, None] + area_b[None, :] - joint, 1)
    return float((iou.max(1, initial=0.0) * area_a).sum() / max(area_a.sum(), 1))
