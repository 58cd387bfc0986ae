"""What the renderer reads from a :class:`~.scene.SceneLayout`: surface tables, hulls, 3-D edges.

:func:`surface_tables` lists every surface of the layout (room faces, box faces, cylinder sides
and caps, spheres) as tensors the ray caster gathers from, with the plane id each planar surface
carries; :func:`object_hulls` and :func:`decoration_hulls` give the boxes that bound each object
and decoration (projected to the screen rectangle each can cover); :func:`world_segments` lists
the straight 3-D edges that become the line ground truth.

>>> import numpy as np
>>> from .scene import SceneConfig, sample_layout
>>> layout = sample_layout(np.random.default_rng(3), SceneConfig())
>>> tables = surface_tables(layout)
>>> int(tables.plane_id.max()) == int(tables.planar.sum()), tables.first_box
(True, 6)
>>> world_segments(layout).shape[1:]
(2, 3)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .materials import material_table
from .scene import SceneLayout, room_face_frame


def _box_axes(yaw: np.ndarray) -> np.ndarray:
    """(B, 3, 3) world directions of the box axes (rows: local x, y, z)."""
    c, s = np.cos(yaw), np.sin(yaw)
    zero, one = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, s, zero], -1), np.stack([-s, c, zero], -1), np.stack([zero, zero, one], -1)], 1)


@dataclass
class SurfaceTables:
    """Per-surface tensors (S = 6 room faces + 6 per box + 2 per cylinder + 1 per sphere).

    ``origin``, ``axis_s``, ``axis_t``, ``normal`` (S, 3) float32 (normal and axes meaningful for
    planar surfaces) and ``frame`` (S, 12), the four side by side (one gather in the renderer), ``offset`` (S,) float64 plane offset ``normal . X = offset``, ``plane_id``
    (S,) int64 (0 for curved), ``material`` (S,) int64, ``planar`` (S,) bool, and the index of the
    first box, cylinder-side, cylinder-cap and sphere surface.
    """

    origin: torch.Tensor
    axis_s: torch.Tensor
    axis_t: torch.Tensor
    normal: torch.Tensor
    frame: torch.Tensor
    offset: torch.Tensor
    plane_id: torch.Tensor
    material: torch.Tensor
    planar: torch.Tensor
    first_box: int
    first_cyl: int
    first_cap: int
    first_sph: int
    materials: torch.Tensor


def surface_tables(layout: SceneLayout, device: torch.device | str = "cpu") -> SurfaceTables:
    """Build the per-surface tables the renderer gathers from."""
    rows = [room_face_frame(layout.room, f) for f in range(6)]
    mats = list(layout.room_material)
    planar = [True] * 6
    axes = _box_axes(layout.box_yaw)
    for b in range(len(layout.box_center)):
        for face in range(6):
            a, sign = face // 2, 1.0 if face % 2 else -1.0
            normal = sign * axes[b, a]
            origin = layout.box_center[b] + sign * layout.box_half[b, a] * axes[b, a]
            others = [axes[b, k] for k in range(3) if k != a]
            ax_s, ax_t = others if a == 2 else (others[0], axes[b, 2])
            rows.append((origin, ax_s, ax_t, normal))
            mats.append(layout.box_material[b])
            planar.append(True)
    first_cyl = len(rows)
    zero3 = np.zeros(3)
    for c in range(len(layout.cyl_base)):
        rows.append((layout.cyl_base[c], zero3, zero3, zero3))
        mats.append(layout.cyl_material[c])
        planar.append(False)
    first_cap = len(rows)
    for c in range(len(layout.cyl_base)):
        top = layout.cyl_base[c] + [0, 0, layout.cyl_height[c]]
        rows.append((top, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0])))
        mats.append(layout.cyl_material[c])
        planar.append(True)
    first_sph = len(rows)
    for s in range(len(layout.sph_center)):
        rows.append((layout.sph_center[s], zero3, zero3, zero3))
        mats.append(layout.sph_material[s])
        planar.append(False)
    arr = [np.stack([r[k] for r in rows]) for k in range(4)]
    planar_t = torch.tensor(planar, device=device)
    plane_id = torch.where(planar_t, torch.cumsum(planar_t.long(), 0), torch.zeros_like(planar_t, dtype=torch.long))
    f32 = {"dtype": torch.float32, "device": device}
    return SurfaceTables(
        origin=torch.tensor(arr[0], **f32), axis_s=torch.tensor(arr[1], **f32), axis_t=torch.tensor(arr[2], **f32),
        normal=torch.tensor(arr[3], **f32), frame=torch.tensor(np.concatenate(arr, 1), **f32),
        offset=torch.tensor((arr[0] * arr[3]).sum(1), dtype=torch.float64, device=device),
        plane_id=plane_id, material=torch.tensor(np.array(mats, dtype=np.int64), device=device), planar=planar_t,
        first_box=6, first_cyl=first_cyl, first_cap=first_cap, first_sph=first_sph,
        materials=material_table(layout.materials, device),
    )


_CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)


def object_hulls(layout: SceneLayout) -> np.ndarray:
    """(B + C + S, 8, 3) world corners of a box around every box, cylinder and sphere (that order)."""
    axes = _box_axes(layout.box_yaw)
    boxes = layout.box_center[:, None] + np.einsum("kc,bc,bcd->bkd", _CUBE, layout.box_half, axes)
    r, h = layout.cyl_radius.reshape(-1, 1), layout.cyl_height.reshape(-1, 1)
    cyl_half = np.concatenate([r, r, h / 2], 1)
    cyl_center = layout.cyl_base.reshape(-1, 3) + np.concatenate([0 * r, 0 * r, h / 2], 1)
    cylinders = cyl_center[:, None] + _CUBE * cyl_half[:, None]
    spheres = layout.sph_center.reshape(-1, 3)[:, None] + _CUBE * layout.sph_radius.reshape(-1, 1, 1)
    return np.concatenate([boxes.reshape(-1, 8, 3), cylinders.reshape(-1, 8, 3), spheres.reshape(-1, 8, 3)], 0)


def decoration_hulls(layout: SceneLayout) -> np.ndarray:
    """(D, 8, 3) world corners of every decoration rectangle, each corner twice (a flat hull in the
    corner order of :func:`object_hulls`: index 4 * is + 2 * it + k)."""
    out = np.zeros((len(layout.deco_host), 8, 3))
    for d, (host, rect) in enumerate(zip(layout.deco_host, layout.deco_rect)):
        origin, ax_s, ax_t, _ = room_face_frame(layout.room, int(host))
        s = np.where(_CUBE[:, 0] > 0, rect[1], rect[0])
        t = np.where(_CUBE[:, 1] > 0, rect[3], rect[2])
        out[d] = origin + s[:, None] * ax_s + t[:, None] * ax_t
    return out


def world_segments(layout: SceneLayout) -> np.ndarray:
    """(L, 2, 3) float64 straight 3-D edges: room junctions, box edges, decoration borders."""
    pairs = np.array([(i, j) for i in range(8) for j in range(i + 1, 8) if np.abs(_CUBE[i] - _CUBE[j]).sum() == 2])
    room_corners = (_CUBE + 1) / 2 * layout.room
    box_corners = object_hulls(layout)[: len(layout.box_center)]
    segs = [room_corners[pairs], box_corners[:, pairs].reshape(-1, 2, 3)]
    corners = decoration_hulls(layout)[:, [0, 4, 6, 2]]  # (s0,t0) (s1,t0) (s1,t1) (s0,t1)
    segs.append(np.stack([corners, np.roll(corners, -1, axis=1)], 2).reshape(-1, 2, 3))
    return np.concatenate(segs, 0)
