"""Batched ray casting of the analytic primitives the synthetic rooms are made of.

Every function takes one ray origin ``origin`` (3,) and ``N`` ray directions ``dirs`` (N, 3) in
world coordinates, tests all primitives of one kind at once, and returns the nearest hit per ray:
``t`` (N,) float (``inf`` where nothing is hit) and ``index`` (N,) int64 (the primitive, or the face
of the room).  Points are ``origin + t * dirs``; directions are not normalised, so when ``dirs``
are camera rays ``((u - cx)/fx, (v - cy)/fy, 1)`` rotated into the world, ``t`` *is* the camera z
depth.  The world is z-up: the floor is ``z = 0``.

>>> import torch
>>> o = torch.tensor([1.0, 1.0, 1.5])
>>> d = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
>>> t, face = intersect_room_interior(o, d, torch.tensor([4.0, 3.0, 2.5]))
>>> t.tolist(), face.tolist()
([3.0, 1.5], [1, 4])
"""

from __future__ import annotations

import torch

#: hits closer than this (metres along a unit-z ray) are ignored, so a surface never hits itself
MIN_DISTANCE = 1e-4


def _check_rays(origin: torch.Tensor, dirs: torch.Tensor) -> None:
    if origin.shape != (3,):
        raise ValueError(f"origin must have shape (3,), got {tuple(origin.shape)}")
    if dirs.ndim != 2 or dirs.shape[1] != 3:
        raise ValueError(f"dirs must have shape (N, 3), got {tuple(dirs.shape)}")


def _nearest(t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Min over the primitive axis 0 of a (P, N) distance table; empty P gives no hits."""
    if t.shape[0] == 0:
        n = t.shape[1]
        return torch.full((n,), float("inf"), device=t.device), torch.zeros(n, dtype=torch.long, device=t.device)
    return t.min(dim=0)


def intersect_room_interior(
    origin: torch.Tensor, dirs: torch.Tensor, size: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Exit point of rays starting inside the axis-aligned room ``[0, size]``.

    Args:
        origin: (3,) ray origin, inside the room.
        dirs: (N, 3) ray directions.
        size: (3,) room extent (width x, depth y, height z) in metres.

    Returns:
        ``t`` (N,) and ``face`` (N,) int64: 0 wall x=0, 1 wall x=W, 2 wall y=0, 3 wall y=D,
        4 floor z=0, 5 ceiling z=H.
    """
    _check_rays(origin, dirs)
    inf = torch.tensor(float("inf"), device=dirs.device)
    t, face = None, None
    for axis in range(3):
        d = dirs[:, axis]
        positive = d > 0
        bound = torch.where(positive, size[axis], torch.zeros((), device=d.device))
        t_axis = torch.where(d == 0, inf, (bound - origin[axis]) / d)
        face_axis = 2 * axis + positive.long()
        if t is None:
            t, face = t_axis, face_axis
        else:
            closer = t_axis < t
            t, face = torch.where(closer, t_axis, t), torch.where(closer, face_axis, face)
    return t, face


def intersect_boxes(
    origin: torch.Tensor, dirs: torch.Tensor, center: torch.Tensor, half: torch.Tensor, yaw: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest entry into boxes rotated by ``yaw`` about the vertical axis (slab method).

    Args:
        origin: (3,) ray origin, outside every box.
        dirs: (N, 3) ray directions.
        center: (B, 3) box centres; half: (B, 3) half extents along the box's own axes;
        yaw: (B,) rotation about +z in radians (box axis x points to (cos, sin, 0)).

    Returns:
        ``t`` (N,) and the box ``index`` (N,).
    """
    _check_rays(origin, dirs)
    cos, sin = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    rel = origin - center
    ox = cos[:, 0] * rel[:, 0] + sin[:, 0] * rel[:, 1]
    oy = -sin[:, 0] * rel[:, 0] + cos[:, 0] * rel[:, 1]
    dx, dy = dirs[:, 0], dirs[:, 1]
    local = (
        (cos * dx + sin * dy, ox[:, None], half[:, 0:1]),
        (cos * dy - sin * dx, oy[:, None], half[:, 1:2]),
        (dirs[:, 2].expand(len(center), -1), rel[:, 2:3], half[:, 2:3]),
    )
    near = far = None
    for d_axis, o_axis, h_axis in local:
        # a ray parallel to a slab gets a huge finite 1/d, so 0 * inf never makes a NaN
        inv = 1.0 / torch.where(d_axis == 0, 1e-20, d_axis)
        mid = -o_axis * inv
        spread = h_axis * inv.abs()
        near = mid - spread if near is None else torch.maximum(near, mid - spread)
        far = mid + spread if far is None else torch.minimum(far, mid + spread)
    hit = (far >= near) & (near > MIN_DISTANCE)
    return _nearest(torch.where(hit, near, torch.full_like(near, float("inf"))))


def _quadratic_near(a: torch.Tensor, half_b: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Smaller positive root of a t^2 + 2 half_b t + c = 0 (inf if none)."""
    disc = half_b * half_b - a * c
    root = (-half_b - disc.clamp_min(0).sqrt()) / a
    ok = (disc >= 0) & (root > MIN_DISTANCE)
    return torch.where(ok, root, torch.full_like(root, float("inf")))


def intersect_spheres(
    origin: torch.Tensor, dirs: torch.Tensor, center: torch.Tensor, radius: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest hit of spheres ``center`` (S, 3), ``radius`` (S,), seen from outside."""
    _check_rays(origin, dirs)
    rel = origin - center
    a = (dirs * dirs).sum(1)[None]
    half_b = rel[:, 0:1] * dirs[:, 0] + rel[:, 1:2] * dirs[:, 1] + rel[:, 2:3] * dirs[:, 2]
    c = (rel * rel).sum(1) - radius * radius
    return _nearest(_quadratic_near(a, half_b, c[:, None]))


def intersect_cylinders(
    origin: torch.Tensor, dirs: torch.Tensor, base: torch.Tensor, radius: torch.Tensor, height: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest hit of vertical capped cylinders standing on ``base`` (C, 3) (centre of the bottom disk).

    Returns ``t`` (N,) and ``index`` (N,) where index ``c`` is the curved side of cylinder ``c`` and
    ``C + c`` its flat top cap.
    """
    _check_rays(origin, dirs)
    rel = origin - base
    dx, dy, dz = dirs[:, 0], dirs[:, 1], dirs[:, 2]
    a = (dx * dx + dy * dy)[None]
    half_b = rel[:, 0:1] * dx + rel[:, 1:2] * dy
    c = (rel[:, 0] ** 2 + rel[:, 1] ** 2 - radius**2)[:, None]
    side = _quadratic_near(a, half_b, c)
    z = rel[:, 2:3] + side * dz
    side = torch.where((z >= 0) & (z <= height[:, None]), side, torch.full_like(side, float("inf")))
    cap = (height[:, None] - rel[:, 2:3]) / dz
    cx = rel[:, 0:1] + cap * dx
    cy = rel[:, 1:2] + cap * dy
    cap_ok = (cap > MIN_DISTANCE) & (cx * cx + cy * cy <= (radius**2)[:, None])
    cap = torch.where(cap_ok, cap, torch.full_like(cap, float("inf")))
    return _nearest(torch.cat([side, cap], dim=0))
