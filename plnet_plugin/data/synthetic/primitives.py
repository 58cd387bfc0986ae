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


def box_entry(
    rel: torch.Tensor, dirs: torch.Tensor, half: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Entry distance into boxes rotated about the vertical (slab method), element-wise.

    All arguments broadcast against each other: ``rel`` (..., 3) ray origin minus box centre,
    ``dirs`` (..., 3), ``half`` (..., 3) half extents along the box axes, ``cos``/``sin`` (...) of
    the box yaw (box axis x points to (cos, sin, 0)).

    Returns:
        ``t`` (...), ``inf`` for a miss, and the entry ``face`` (...) int64: ``2 * axis + 1`` for
        the face at ``+half[axis]``, ``2 * axis`` for the face at ``-half[axis]``.
    """
    rx, ry, rz = rel.unbind(-1)
    dx, dy, dz = dirs.unbind(-1)
    hx, hy, hz = half.unbind(-1)
    near = far = face = None
    for axis, (d_axis, o_axis, h_axis) in enumerate(((cos * dx + sin * dy, cos * rx + sin * ry, hx),
                                                     (cos * dy - sin * dx, cos * ry - sin * rx, hy), (dz, rz, hz))):
        # a ray parallel to a slab gets a huge finite 1/d, so 0 * inf never makes a NaN
        inv = 1.0 / torch.where(d_axis == 0, 1e-20, d_axis)
        mid = -o_axis * inv
        spread = h_axis * inv.abs()
        enter, leave = mid - spread, mid + spread
        face_axis = 2 * axis + (d_axis < 0).long()
        if near is None:
            near, far, face = enter, leave, face_axis
        else:
            later = enter > near
            face = torch.where(later, face_axis, face)
            near = torch.where(later, enter, near)
            far = torch.minimum(far, leave)
    hit = (far >= near) & (near > MIN_DISTANCE)
    return torch.where(hit, near, torch.full_like(near, float("inf"))), face


def _quadratic_near(a: torch.Tensor, half_b: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Smaller positive root of a t^2 + 2 half_b t + c = 0 (inf if none)."""
    disc = half_b * half_b - a * c
    root = (-half_b - disc.clamp_min(0).sqrt()) / a
    ok = (disc >= 0) & (root > MIN_DISTANCE)
    return torch.where(ok, root, torch.full_like(root, float("inf")))


def sphere_entry(rel: torch.Tensor, dirs: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
    """Entry distance into spheres, element-wise: ``rel`` (..., 3) origin minus centre, ``dirs``
    (..., 3), ``radius`` (...), broadcasting. Returns ``t`` (...), ``inf`` for a miss."""
    rx, ry, rz = rel.unbind(-1)
    dx, dy, dz = dirs.unbind(-1)
    a = dx * dx + dy * dy + dz * dz
    half_b = rx * dx + ry * dy + rz * dz
    c = rx * rx + ry * ry + rz * rz - radius * radius
    return _quadratic_near(a, half_b, c)


def cylinder_entry(
    rel: torch.Tensor, dirs: torch.Tensor, radius: torch.Tensor, height: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Hits of vertical capped cylinders, element-wise: ``rel`` (..., 3) origin minus the centre of
    the bottom disk, ``dirs`` (..., 3), ``radius``, ``height`` (...), broadcasting.

    Returns ``(t_side, t_cap)`` (...): distance to the curved side and to the flat top cap.
    """
    rx, ry, rz = rel.unbind(-1)
    dx, dy, dz = dirs.unbind(-1)
    inf = torch.tensor(float("inf"), device=rel.device)
    side = _quadratic_near(dx * dx + dy * dy, rx * dx + ry * dy, rx * rx + ry * ry - radius * radius)
    z = rz + side * dz
    side = torch.where((z >= 0) & (z <= height), side, inf)
    cap = (height - rz) / dz
    cx, cy = rx + cap * dx, ry + cap * dy
    cap = torch.where((cap > MIN_DISTANCE) & (cx * cx + cy * cy <= radius * radius), cap, inf)
    return side, cap


def intersect_boxes(
    origin: torch.Tensor, dirs: torch.Tensor, center: torch.Tensor, half: torch.Tensor, yaw: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest entry into boxes rotated by ``yaw`` about the vertical axis, all rays x all boxes.

    Args:
        origin: (3,) ray origin, outside every box.
        dirs: (N, 3) ray directions.
        center: (B, 3) box centres; half: (B, 3) half extents along the box's own axes;
        yaw: (B,) rotation about +z in radians (box axis x points to (cos, sin, 0)).

    Returns:
        ``t`` (N,) and the box ``index`` (N,).
    """
    _check_rays(origin, dirs)
    t, _ = box_entry((origin - center)[:, None], dirs[None], half[:, None], torch.cos(yaw)[:, None],
                     torch.sin(yaw)[:, None])
    return _nearest(t)


def intersect_spheres(
    origin: torch.Tensor, dirs: torch.Tensor, center: torch.Tensor, radius: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest hit of spheres ``center`` (S, 3), ``radius`` (S,), seen from outside, all rays x all spheres."""
    _check_rays(origin, dirs)
    return _nearest(sphere_entry((origin - center)[:, None], dirs[None], radius[:, None]))


def intersect_cylinders(
    origin: torch.Tensor, dirs: torch.Tensor, base: torch.Tensor, radius: torch.Tensor, height: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest hit of vertical capped cylinders standing on ``base`` (C, 3) (centre of the bottom disk).

    Returns ``t`` (N,) and ``index`` (N,) where index ``c`` is the curved side of cylinder ``c`` and
    ``C + c`` its flat top cap.
    """
    _check_rays(origin, dirs)
    side, cap = cylinder_entry((origin - base)[:, None], dirs[None], radius[:, None], height[:, None])
    return _nearest(torch.cat([side, cap], dim=0))


#: the 12 edges of a parallelepiped whose 8 corners are ordered 4 * ix + 2 * iy + iz
HULL_EDGES = torch.tensor([(i, j) for i in range(8) for j in range(i + 1, 8) if (i ^ j).bit_count() == 1])


def screen_rectangles(corners: torch.Tensor, K: torch.Tensor, height: int, width: int, near: float = 0.05) -> torch.Tensor:
    """Conservative pixel rectangles of objects inside parallelepiped hulls.

    The part of each hull in front of the plane z = ``near`` (its corners there and the points
    where its edges cross the plane) is projected and bounded.

    Args:
        corners: (P, 8, 3) camera-frame hull corners, ordered ``4 * ix + 2 * iy + iz``.
        K: (3, 3) intrinsics; height, width: image size.

    Returns:
        (P, 4) int64 ``(u0, u1, v0, v1)``, inclusive; empty (u1 < u0) for objects behind the
        camera or off-screen.
    """
    if corners.ndim != 3 or corners.shape[1:] != (8, 3):
        raise ValueError(f"corners must have shape (P, 8, 3), got {tuple(corners.shape)}")
    edges = HULL_EDGES.to(corners.device)
    a, b = corners[:, edges[:, 0]], corners[:, edges[:, 1]]
    za, zb = a[..., 2] - near, b[..., 2] - near
    crossing = za * zb < 0
    s = (za / torch.where(crossing, za - zb, torch.ones_like(za)))[..., None]
    points = torch.cat([corners, a + s * (b - a)], 1)
    valid = torch.cat([corners[..., 2] >= near, crossing], 1)
    z = points[..., 2].clamp_min(near)
    u = K[0, 0] * points[..., 0] / z + K[0, 2]
    v = K[1, 1] * points[..., 1] / z + K[1, 2]
    inf = torch.tensor(float("inf"), device=corners.device)
    lo_u, hi_u = torch.where(valid, u, inf).amin(1), torch.where(valid, u, -inf).amax(1)
    lo_v, hi_v = torch.where(valid, v, inf).amin(1), torch.where(valid, v, -inf).amax(1)
    visible = valid.any(1)
    rect = torch.stack([lo_u.floor().clamp(0, width), hi_u.ceil().clamp(-1, width - 1),
                        lo_v.floor().clamp(0, height), hi_v.ceil().clamp(-1, height - 1)], 1)
    rect = torch.where(visible[:, None], rect, torch.tensor([0.0, -1.0, 0.0, -1.0], device=corners.device))
    return rect.long()


def rectangle_pairs(rects: torch.Tensor, width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """All (object, pixel) pairs inside the pixel rectangles ``rects`` (P, 4) of :func:`screen_rectangles`.

    Returns ``(obj, pixel)`` (M,) int64, pixel = v * width + u.
    """
    w = (rects[:, 1] - rects[:, 0] + 1).clamp_min(0)
    h = (rects[:, 3] - rects[:, 2] + 1).clamp_min(0)
    counts = w * h
    obj = torch.repeat_interleave(torch.arange(len(rects), device=rects.device), counts)
    start = torch.cumsum(counts, 0) - counts
    local = torch.arange(len(obj), device=rects.device) - start[obj]
    wo = w[obj]
    pixel = (rects[obj, 2] + local // wo) * width + rects[obj, 0] + local % wo
    return obj, pixel


def nearest_per_pixel(t: torch.Tensor, obj: torch.Tensor, pixel: torch.Tensor, n: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Reduce pair distances ``t`` (M,) to the nearest object per pixel: ``t`` (n,) (inf if none)
    and ``index`` (n,) (the largest object index among exact ties, so the result is deterministic)."""
    best = torch.full((n,), float("inf"), device=t.device).scatter_reduce(0, pixel, t, "amin")
    winner = (t == best[pixel]) & torch.isfinite(t)
    index = torch.zeros(n, dtype=torch.long, device=t.device).scatter_reduce(
        0, pixel[winner], obj[winner], "amax")
    return best, index
