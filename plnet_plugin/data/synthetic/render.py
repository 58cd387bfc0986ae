"""Ray-cast rendering of a synthetic room: colour, depth, plane ids and visible 3-D line segments.

:class:`SyntheticScene` samples a room and a handheld trajectory from a seed and renders any frame
on demand, with no disk access.  The centre ray of a pixel passes through the integer pixel
position ``((u - cx)/fx, (v - cy)/fy, 1)``; the returned depth is the camera z of its hit (not the
ray length).  With ``supersample=s`` (odd) the colour is the mean linear radiance of s x s rays on
a regular grid over the pixel's footprint, as a camera integrates light over its pixel area;
depth, plane ids and lines stay those of the centre ray.  One ray per pixel (``s = 1``) aliases
fine albedo patterns differently from view to view.  Shading is Lambertian (static point lights
with inverse-square fall-off plus ambient, a view-independent darkening near the room's edges, no
shadows, no specular), so a surface point has the same colour in every view.

Rays are cast against the room (all pixels at once) and against every box, cylinder and sphere
on the (object, pixel) pairs inside the object's conservative screen rectangle, then reduced to
the nearest hit per pixel (scatter-min); the cost follows the objects' image area, not
objects x pixels.

>>> scene = SyntheticScene(seed=0, height=24, width=32, num_frames=10)
>>> f = scene.render(3)
>>> f["rgb"].shape, f["depth"].dtype, f["planes"].shape, f["K"].shape, f["pose"].shape
(torch.Size([24, 32, 3]), torch.float32, torch.Size([24, 32]), torch.Size([3, 3]), torch.Size([4, 4]))
"""

from __future__ import annotations

import numpy as np
import torch

from .materials import albedo, noise_table
from .primitives import (
    box_entry,
    cylinder_entry,
    intersect_room_interior,
    nearest_per_pixel,
    rectangle_pairs,
    screen_rectangles,
    sphere_entry,
)
from .scene import SceneConfig, SceneLayout, sample_layout
from .surfaces import decoration_hulls, object_hulls, surface_tables, world_segments

#: NYU Depth V2 Kinect colour intrinsics at 640 x 480 (fx, fy, cx, cy)
NYU_INTRINSICS = (518.8579, 519.4696, 325.5824, 253.7362)

#: rows rendered at once: bands of ~25k pixels (at W=320) keep temporaries in cache and off fresh pages on CPU
BAND_ROWS = 80
#: display gamma applied to the linear radiance (through a 4096-entry table)
GAMMA = 2.2


def nyu_intrinsics(height: int, width: int) -> torch.Tensor:
    """(3, 3) float64 NYU intrinsics scaled to ``height`` x ``width`` (fx, cx by W/640; fy, cy by H/480)."""
    fx, fy, cx, cy = NYU_INTRINSICS
    sx, sy = width / 640.0, height / 480.0
    return torch.tensor([[fx * sx, 0.0, cx * sx], [0.0, fy * sy, cy * sy], [0.0, 0.0, 1.0]], dtype=torch.float64)


def _clip_rows(rects: torch.Tensor, row0: int, rows: int) -> torch.Tensor:
    """Pixel rectangles (P, 4) clipped to the band of ``rows`` rows from ``row0``, in band coordinates."""
    return torch.stack([rects[:, 0], rects[:, 1], rects[:, 2].clamp_min(row0) - row0,
                        rects[:, 3].clamp_max(row0 + rows - 1) - row0], 1)


def _max3x3(image: torch.Tensor) -> torch.Tensor:
    """(H, W) maximum over each pixel's 3 x 3 neighbourhood (inside the image), as separable shifts."""
    rows = image.clone()
    rows[1:] = torch.maximum(rows[1:], image[:-1])
    rows[:-1] = torch.maximum(rows[:-1], image[1:])
    out = rows.clone()
    out[:, 1:] = torch.maximum(out[:, 1:], rows[:, :-1])
    out[:, :-1] = torch.maximum(out[:, :-1], rows[:, 1:])
    return out


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Row-wise dot product of (N, 3) tensors (column products beat a reduction over 3 on CPU)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


class SyntheticScene:
    """A procedurally generated room seen by a handheld camera; frames are rendered on demand.

    Args:
        seed: scene seed; the same seed gives the same room, trajectory and pixels.
        height, width: output resolution in pixels.
        num_frames: length of the video (frame indices 0..num_frames-1).
        config: :class:`SceneConfig` ranges (default: ``SceneConfig()``).
        noise_std: standard deviation of additive Gaussian sensor noise on the [0, 1] colour
            (default 0: exact brightness constancy); the noise is seeded by (seed, frame).
        supersample: rays per pixel along each axis, odd (default 1). The colour averages the
            s x s rays at offsets ``(i - (s - 1) / 2) / s`` pixels, in linear radiance before the
            gamma; the centre ray (offset 0) gives depth and plane ids, so they do not depend on s.
            Ray casting and shading grow as s^2 (a 96x128 frame: 9.8 ms of CPU at s = 1,
            47 ms at s = 3).
        device: torch device the renderer runs on.

    ``render(i)`` returns a dict: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres,
    ``planes`` (H, W) int64 plane ids (0 = curved), ``K`` (3, 3) float64, ``pose`` (4, 4)
    float64 camera-to-world, ``lines``: list of ``{"p3d": [[X, Y, Z], [X, Y, Z]], "p2d": [[u, v],
    [u, v]]}`` with 3-D endpoints in the frame's camera coordinates (OpenCV: x right, y down,
    z forward), all tensors on CPU.
    """

    def __init__(
        self,
        seed: int,
        height: int = 240,
        width: int = 320,
        num_frames: int = 300,
        config: SceneConfig | None = None,
        noise_std: float = 0.0,
        supersample: int = 1,
        device: torch.device | str = "cpu",
    ):
        for name, value in (("height", height), ("width", width), ("num_frames", num_frames)):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if noise_std < 0:
            raise ValueError(f"noise_std must be >= 0, got {noise_std}")
        if not isinstance(supersample, int) or supersample < 1 or supersample % 2 == 0:
            raise ValueError(f"supersample must be an odd positive int, got {supersample!r}")
        self.seed, self.height, self.width, self.num_frames = int(seed), height, width, num_frames
        self.noise_std, self.supersample, self.device = float(noise_std), supersample, torch.device(device)
        rng = np.random.default_rng([int(seed), 0x5CE7E])
        self.layout: SceneLayout = sample_layout(rng, config or SceneConfig())
        self.surfaces = surface_tables(self.layout, self.device)
        self.noise = noise_table(rng, self.device)
        self.K = nyu_intrinsics(height, width)
        self.poses = torch.from_numpy(self.layout.trajectory.poses(np.arange(num_frames)))
        self.segments = torch.from_numpy(world_segments(self.layout))
        self._build_tensors()

    def _build_tensors(self) -> None:
        L, dev = self.layout, self.device
        f32 = {"dtype": torch.float32, "device": dev}
        self._room = torch.tensor(L.room, **f32)
        yaw = torch.tensor(L.box_yaw, **f32)
        self._box_packed = torch.cat([torch.tensor(L.box_center, **f32).reshape(-1, 3),
                                      torch.tensor(L.box_half, **f32).reshape(-1, 3),
                                      torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]], 1)
        self._cyl_packed = torch.tensor(np.concatenate([L.cyl_base.reshape(-1, 3), L.cyl_radius.reshape(-1, 1),
                                                        L.cyl_height.reshape(-1, 1)], 1), **f32)
        self._sph_packed = torch.tensor(np.concatenate([L.sph_center.reshape(-1, 3), L.sph_radius.reshape(-1, 1)], 1),
                                        **f32)
        objects = object_hulls(L)
        self._n_objects = len(objects)
        self._hulls = torch.tensor(np.concatenate([objects, decoration_hulls(L)]), **f32)
        self._deco_host = torch.tensor(L.deco_host, dtype=torch.long, device=dev)
        self._deco_rect = torch.tensor(L.deco_rect, **f32).reshape(-1, 4)
        self._deco_material = torch.tensor(L.deco_material, dtype=torch.long, device=dev)
        self._deco_corner = self._deco_rect[:, [0, 2]].contiguous()
        self._light_pos = torch.tensor(L.light_pos, **f32)
        self._light_power = torch.tensor(L.light_power, **f32)
        self._ambient = torch.tensor(L.ambient, **f32)
        # the ray grid: s x s rays per pixel, ray (s u + i, s v + j) at pixel offset (i - c, j - c) / s
        s, c = self.supersample, (self.supersample - 1) // 2
        self._grid_height, self._grid_width = s * self.height, s * self.width
        self._grid_K = self.K.clone()
        self._grid_K[:2, :] *= s
        self._grid_K[:2, 2] += c
        K = self._grid_K
        v, u = torch.meshgrid(torch.arange(self._grid_height, dtype=torch.float64),
                              torch.arange(self._grid_width, dtype=torch.float64), indexing="ij")
        rays = torch.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], torch.ones_like(u)], -1)
        self._rays = rays.reshape(-1, 3).to(**f32)
        self._gamma = torch.linspace(0, 1, 4096, **f32) ** (1 / GAMMA)

    def __len__(self) -> int:
        return self.num_frames

    def _cast(
        self, origin: torch.Tensor, dirs: torch.Tensor, rects: torch.Tensor, row0: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Nearest hit of the rays of the pixel rows starting at ``row0`` (``dirs`` (N, 3), whole rows).

        Boxes, cylinders and spheres are only tested on the (object, pixel) pairs inside each
        object's conservative screen rectangle ``rects`` (P, 4), so the work follows the objects'
        image area. Returns depth ``t`` (N,) and surface index (N,).
        """
        S, n = self.surfaces, len(dirs)
        t, surface = intersect_room_interior(origin, dirs, self._room)
        obj, pixel = rectangle_pairs(_clip_rows(rects, row0, n // self._grid_width), self._grid_width)
        d = dirs.index_select(0, pixel)
        n_box, n_cyl = len(self._box_packed), len(self._cyl_packed)
        # pairs come grouped by object, and objects are ordered boxes, cylinders, spheres
        ends = torch.searchsorted(obj, torch.tensor([n_box, n_box + n_cyl, len(rects)], device=obj.device)).tolist()
        for kind, (lo, hi) in enumerate(zip([0] + ends[:2], ends)):
            if hi == lo:
                continue
            o, pix, dk = obj[lo:hi], pixel[lo:hi], d[lo:hi]
            if kind == 0:
                p = self._box_packed.index_select(0, o)
                t_pair, face = box_entry(origin - p[:, 0:3], dk, p[:, 3:6], p[:, 6], p[:, 7])
                t_k, index = nearest_per_pixel(t_pair, 6 * o + face, pix, n)
                surface_k = S.first_box + index
            elif kind == 1:
                c = o - n_box
                p = self._cyl_packed.index_select(0, c)
                side, cap = cylinder_entry(origin - p[:, 0:3], dk, p[:, 3], p[:, 4])
                on_cap = cap < side
                t_k, index = nearest_per_pixel(torch.minimum(side, cap), torch.where(on_cap, n_cyl + c, c), pix, n)
                surface_k = S.first_cyl + index  # caps follow the sides in the surface table
            else:
                c = o - n_box - n_cyl
                p = self._sph_packed.index_select(0, c)
                t_k, index = nearest_per_pixel(sphere_entry(origin - p[:, 0:3], dk, p[:, 3]), c, pix, n)
                surface_k = S.first_sph + index
            closer = t_k < t
            surface = torch.where(closer, surface_k, surface)
            t = torch.where(closer, t_k, t)
        return t, surface

    def _shade(
        self, dirs: torch.Tensor, origin: torch.Tensor, t: torch.Tensor, surface: torch.Tensor, deco_rects: torch.Tensor,
        row0: int,
    ) -> torch.Tensor:
        """Linear colour (N, 3) in [0, 1] of the band's hits (decorations from ``deco_rects``)."""
        S = self.surfaces
        points = origin + t[:, None] * dirs
        frame = S.frame.index_select(0, surface)
        rel = points - frame[:, 0:3]
        normal = frame[:, 9:12]
        st = torch.stack([_dot(rel, frame[:, 3:6]), _dot(rel, frame[:, 6:9])], 1)
        curved = ~S.planar.index_select(0, surface)
        if bool(curved.any()):
            is_sphere = surface >= S.first_sph
            radial = torch.where(is_sphere[:, None], rel, rel * torch.tensor([1.0, 1.0, 0.0], device=rel.device))
            radius = radial.norm(dim=1, keepdim=True).clamp_min(1e-6)
            curved_st = torch.stack([torch.atan2(rel[:, 1], rel[:, 0]) * radius[:, 0], rel[:, 2]], 1)
            normal = torch.where(curved[:, None], radial / radius, normal)
            st = torch.where(curved[:, None], curved_st, st)
        material = S.material.index_select(0, surface)
        salt = surface
        if len(self._deco_host):
            # decorations: test only the (decoration, pixel) pairs inside their screen rectangles
            W = self._grid_width
            deco, pixel = rectangle_pairs(_clip_rows(deco_rects, row0, len(dirs) // W), W)
            r = self._deco_rect.index_select(0, deco)
            st_p = st.index_select(0, pixel)
            inside = ((surface.index_select(0, pixel) == self._deco_host.index_select(0, deco))
                      & (st_p[:, 0] >= r[:, 0]) & (st_p[:, 0] <= r[:, 1]) & (st_p[:, 1] >= r[:, 2]) & (st_p[:, 1] <= r[:, 3]))
            # decorations do not overlap, so at most one matches; 0 = none, else decoration + 1
            which = torch.zeros(len(dirs), dtype=torch.long, device=dirs.device).scatter_reduce(
                0, pixel[inside], deco[inside] + 1, "amax")
            on_deco = which > 0
            deco = (which - 1).clamp_min(0)
            material = torch.where(on_deco, self._deco_material.index_select(0, deco), material)
            salt = torch.where(on_deco, 10_000 + deco, salt)
            st = torch.where(on_deco[:, None], st - self._deco_corner.index_select(0, deco), st)
        light = self._irradiance(points, normal) * self._corner_occlusion(points, surface)[:, None]
        return albedo(st, material, S.materials, self.noise, salt) * light

    def _corner_occlusion(self, points: torch.Tensor, surface: torch.Tensor) -> torch.Tensor:
        """(N,) view-independent darkening near the room's concave edges and near the floor:
        ``1 - 0.2 exp(-d / 0.1 m)`` with ``d`` the distance to the nearest room face other than the
        point's own, a cheap stand-in for ambient occlusion that keeps brightness constancy."""
        gaps = torch.cat([points, self._room - points], 1)  # distances to faces x=0, y=0, z=0, x=W, ...
        own = torch.where(surface < 6, (surface % 2) * 3 + surface // 2, -1)
        gaps = torch.where(torch.arange(6, device=points.device) == own[:, None], torch.inf, gaps)
        return 1 - 0.2 * torch.exp(-gaps.amin(1).clamp_min(0) / 0.1)

    def _irradiance(self, points: torch.Tensor, normal: torch.Tensor) -> torch.Tensor:
        """(N, 3) Lambertian irradiance: ambient + sum of point lights with inverse-square fall-off."""
        total = self._ambient.expand(len(points), 3)
        for light, power in zip(self._light_pos, self._light_power):
            to_light = light - points
            dist2 = _dot(to_light, to_light)
            cosine = (_dot(to_light, normal) * dist2.rsqrt()).clamp_min(0)
            total = total + (cosine / (1 + dist2 / 4.0))[:, None] * power
        return total

    def render(self, index: int) -> dict:
        """Render frame ``index`` (see the class docstring for the returned dict)."""
        if not 0 <= index < self.num_frames:
            raise ValueError(f"index must be in [0, {self.num_frames}), got {index}")
        pose = self.poses[index]
        R = pose[:3, :3].to(self._rays)
        origin = pose[:3, 3].to(self._rays)
        dirs = self._rays[:, 0:1] * R[:, 0] + self._rays[:, 1:2] * R[:, 1] + R[:, 2]
        H, W = self._grid_height, self._grid_width
        rects = screen_rectangles((self._hulls - origin) @ R, self._grid_K.to(dirs), H, W)
        rects, deco_rects = rects[: self._n_objects], rects[self._n_objects :]
        parts = []
        for row0 in range(0, H, BAND_ROWS):
            band = dirs[row0 * W : min(H, row0 + BAND_ROWS) * W]
            t, surface = self._cast(origin, band, rects, row0)
            parts.append((t, self._shade(band, origin, t, surface, deco_rects, row0), surface))
        depth, colour, surface = (torch.cat(p) for p in zip(*parts))
        s, c = self.supersample, (self.supersample - 1) // 2
        H, W = self.height, self.width
        depth = depth.reshape(H, s, W, s)[:, c, :, c].reshape(-1)
        surface = surface.reshape(H, s, W, s)[:, c, :, c].reshape(-1)
        colour = colour.reshape(H, s, W, s, 3).mean(dim=(1, 3)).reshape(-1, 3)
        levels = len(self._gamma) - 1
        colour = self._gamma.take((colour.clamp(0, 1) * levels + 0.5).long())
        if self.noise_std > 0:
            gen = torch.Generator(device="cpu").manual_seed(self.seed * 1_000_003 + index)
            colour = colour + self.noise_std * torch.randn(colour.shape, generator=gen).to(colour)
        rgb = (colour.clamp(0, 1) * 255 + 0.5).to(torch.uint8).reshape(H, W, 3).cpu()
        depth = depth.reshape(H, W).cpu()
        planes = self.surfaces.plane_id.index_select(0, surface).reshape(H, W).cpu()
        lines = visible_segments(self.segments, pose, self.K, depth)
        return {"rgb": rgb, "depth": depth, "planes": planes, "K": self.K.clone(), "pose": pose.clone(), "lines": lines}


def visible_segments(
    segments: torch.Tensor,
    pose: torch.Tensor,
    K: torch.Tensor,
    depth: torch.Tensor,
    samples: int = 256,
    near: float = 0.05,
    min_pixels: float = 4.0,
    tolerance: float = 0.02,
) -> list[dict]:
    """Visible parts of world segments in one frame, in camera coordinates and pixels.

    Each segment is clipped to the view frustum (z > ``near``, 0 <= u <= W-1, 0 <= v <= H-1), sampled at
    ``samples`` points, and a sample is visible where the largest depth of the 3 x 3 pixels around
    its projection is at least ``(1 - tolerance)`` times its own depth minus 1 cm (an edge sits on
    a depth discontinuity, so one of its neighbours sees it or what lies behind it).  Each run of
    visible samples becomes one segment; runs shorter than ``min_pixels`` are dropped.

    Args:
        segments: (L, 2, 3) world endpoints; pose: (4, 4) camera-to-world; K: (3, 3);
        depth: (H, W) rendered depth of the frame.

    Returns:
        list of ``{"p3d": [[X, Y, Z], [X, Y, Z]], "p2d": [[u, v], [u, v]]}`` (camera frame).
    """
    if segments.ndim != 3 or segments.shape[1:] != (2, 3):
        raise ValueError(f"segments must have shape (L, 2, 3), got {tuple(segments.shape)}")
    H, W = depth.shape
    K = K.to(torch.float64)
    w2c = torch.linalg.inv(pose.to(torch.float64))
    cam = segments.to(torch.float64) @ w2c[:3, :3].T + w2c[:3, 3]
    a, b = cam[:, 0], cam[:, 1]
    # Liang-Barsky clipping of a + s (b - a), s in [0, 1], against z > near and the pixel range
    # [0, W-1] x [0, H-1], written as linear constraints on the camera point: u >= 0 <=> fx x + cx z >= 0
    fx, fy, cx, cy = (float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    planes = torch.tensor([[0.0, 0.0, 1.0, -near], [fx, 0.0, cx, 0.0], [-fx, 0.0, W - 1 - cx, 0.0],
                           [0.0, fy, cy, 0.0], [0.0, -fy, H - 1 - cy, 0.0]], dtype=torch.float64)
    fa = a @ planes[:, :3].T + planes[:, 3]
    fb = b @ planes[:, :3].T + planes[:, 3]
    denom = fa - fb
    cross = fa / torch.where(denom == 0, torch.ones_like(denom), denom)
    entering = (fa < 0) & (fb >= 0)
    leaving = (fa >= 0) & (fb < 0)
    s0 = torch.where(entering, cross, torch.zeros_like(cross)).amax(1)
    s1 = torch.where(leaving, cross, torch.ones_like(cross)).amin(1)
    outside = ((fa < 0) & (fb < 0)).any(1)
    keep = (~outside) & (s1 > s0)
    a, b, s0, s1 = a[keep], b[keep], s0[keep], s1[keep]
    if len(a) == 0:
        return []
    s = s0[:, None] + (s1 - s0)[:, None] * torch.linspace(0, 1, samples, dtype=torch.float64)
    pts = a[:, None] + s[..., None] * (b - a)[:, None]
    u = fx * pts[..., 0] / pts[..., 2] + cx
    v = fy * pts[..., 1] / pts[..., 2] + cy
    far = _max3x3(depth).double()
    ui = u.round().long().clamp(0, W - 1)
    vi = v.round().long().clamp(0, H - 1)
    z = pts[..., 2]
    visible = far[vi, ui] >= z * (1 - tolerance) - 0.01
    padded = torch.nn.functional.pad(visible, (1, 1))
    starts = torch.nonzero(padded[:, 1:-1] & ~padded[:, :-2])
    ends = torch.nonzero(padded[:, 1:-1] & ~padded[:, 2:])
    seg, i0, i1 = starts[:, 0], starts[:, 1], ends[:, 1]
    p0, p1 = pts[seg, i0], pts[seg, i1]
    q0 = torch.stack([u[seg, i0], v[seg, i0]], 1)
    q1 = torch.stack([u[seg, i1], v[seg, i1]], 1)
    long_enough = (q1 - q0).norm(dim=1) >= min_pixels
    p3d = torch.stack([p0, p1], 1)[long_enough]
    p2d = torch.stack([q0, q1], 1)[long_enough]
    return [{"p3d": p.tolist(), "p2d": q.tolist()} for p, q in zip(p3d, p2d)]
