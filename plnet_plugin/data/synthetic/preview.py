"""Contact sheet of rendered frames: colour, depth, plane ids, ground-truth lines (one row per frame).

>>> from plnet_plugin.data.synthetic import SyntheticScene
>>> sheet = preview_sheet(SyntheticScene(seed=0, height=24, width=32, num_frames=4), [0, 3])
>>> sheet.shape
(48, 128, 3)
"""

from __future__ import annotations

import cv2
import numpy as np

from .render import SyntheticScene


def _plane_colours(planes: np.ndarray) -> np.ndarray:
    rng = np.random.default_rng(12345)
    palette = rng.integers(40, 256, size=(int(planes.max()) + 1, 3), dtype=np.uint8)
    palette[0] = 0
    return palette[planes]


def preview_sheet(scene: SyntheticScene, frames: list[int], max_depth: float = 8.0) -> np.ndarray:
    """(len(frames) * H, 4 * W, 3) uint8 RGB image: rgb | depth (turbo, 0..max_depth m) | planes | lines."""
    if not frames:
        raise ValueError("frames must name at least one frame index")
    rows = []
    for index in frames:
        f = scene.render(index)
        rgb = f["rgb"].numpy()
        depth = np.clip(f["depth"].numpy() / max_depth * 255, 0, 255).astype(np.uint8)
        depth_rgb = cv2.applyColorMap(depth, cv2.COLORMAP_TURBO)[..., ::-1]
        planes = _plane_colours(f["planes"].numpy())
        lines = (rgb // 2).copy()
        for seg in f["lines"]:
            (u0, v0), (u1, v1) = seg["p2d"]
            cv2.line(lines, (round(u0), round(v0)), (round(u1), round(v1)), (255, 230, 0), 1, cv2.LINE_AA)
        rows.append(np.concatenate([rgb, depth_rgb, planes, lines], axis=1))
    return np.concatenate(rows, axis=0)
