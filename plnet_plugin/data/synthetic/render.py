"""Ray-cast rendering of a synthetic room: colour, depth, plane ids and visible 3-D line segments.

:class:`SyntheticScene` samples a room and a handheld trajectory from a seed and renders any frame
on demand, with no disk access.  One ray per pixel through the integer pixel position
``((u - cx)/fx, (v - cy)/fy, 1)``; the returned depth is the camera z of the hit (not the ray
length).  Shading is Lambertian (static point lights with inverse-square fall-off plus ambient, no
shadows, no specular), so a surface point has the same colour in every view.

>>> scene = SyntheticScene(seed=0, height=24, width=32, num_frames=10)
>>> f = scene.render(3)
>>> f["rgb"].shape, f["depth"].dtype, f["planes"].shape, f["K"].shape, f["pose"].shape
(torch.Size([24, 32, 3]), torch.float32, torch.Size([24, 32]), torch.Size([3, 3]), torch.Size([4, 4]))
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .materials import albedo, noise_table
from .primitives import intersect_boxes, intersect_cylinders, intersect_room_interior, intersect_spheres
from .scene import SceneConfig, SceneLayout, sample_layout, surface_tables, world_segments

#: NYU Depth V2 Kinect colour intrinsics at 640 x 480 (fx, fy, cx, cy)
NYU_INTRINSICS = (518.8579, 519.4696, 325.5824, 253.7362)

#: display gamma applied to the linear radiance (through a 4096-entry table)
GAMMA = 2.2


def nyu_intrinsics(height: int, width: int) -> torch.Tensor:
    """(3, 3) float64 NYU intrinsics scaled to ``height`` x ``width`` (fx, cx by W/640; fy, cy by H/480)."""
    fx, fy, cx, cy = NYU_INTRINSICS
    sx, sy = width / 640.0, height / 480.0
    return torch.tensor([[fx * sx, 0.0, cx * sx], [0.0, fy * sy, cy * sy], [0.0, 0.0, 1.0]], dtype=torch.float64)


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Row-wise dot product of (N, 3) tensors (column products beat a reduction over 3 on CPU)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


class SyntheticScene:
    """A procedurally generated room seen by a handheld camera; frames are rendered on demand.

    Args:
        seed: scene seed; the same seed gives the same room, trajectory and pixels.
        height, width: output resolution in pixels.
        num_frames: length of the video (frame indices 0..num_frames-1).
        config: :class:`SceneConfig` ranges; defaults follow issue 3.
        noise_std: standard deviation of additive Gaussian sensor noise on the [0, 1] colour
            (default 0: exact brightness constancy); the noise is seeded by (seed, frame).
        device: torch device the renderer runs on.
        chunk: rays traced at once (pixel blocks keep the (primitives x rays) tables in cache on
            CPU); ``None`` traces the whole image at once (best on a GPU).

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
        device: torch.device | str = "cpu",
        chunk: int | None = 16384,
    ):
        for name, value in (("height", height), ("width", width), ("num_frames", num_frames)):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if noise_std < 0:
            raise ValueError(f"noise_std must be >= 0, got {noise_std}")
        if chunk is not None and chunk < 1:
            raise ValueError(f"chunk must be None or a positive int, got {chunk}")
        self.seed, self.height, self.width, self.num_frames = int(seed), height, width, num_frames
        self.noise_std, self.device, self.chunk = float(noise_std), torch.device(device), chunk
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
        f32 = dict(dtype=torch.float32, device=dev)
        self._room = torch.tensor(L.room, **f32)
        self._box = (torch.tensor(L.box_center, **f32), torch.tensor(L.box_half, **f32), torch.tensor(L.box_yaw, **f32))
        self._cyl = (torch.tensor(L.cyl_base, **f32).reshape(-1, 3), torch.tensor(L.cyl_radius, **f32),
                     torch.tensor(L.cyl_height, **f32))
        self._sph = (torch.tensor(L.sph_center, **f32).reshape(-1, 3), torch.tensor(L.sph_radius, **f32))
        self._deco_host = torch.tensor(L.deco_host, dtype=torch.long, device=dev)
        self._deco_rect = torch.tensor(L.deco_rect, **f32).reshape(-1, 4)
        self._deco_material = torch.tensor(L.deco_material, dtype=torch.long, device=dev)
        self._deco_corner = self._deco_rect[:, [0, 2]].contiguous()
        self._light_pos = torch.tensor(L.light_pos, **f32)
        self._light_power = torch.tensor(L.light_power, **f32)
        self._ambient = torch.tensor(L.ambient, **f32)
        K = self.K
        v, u = torch.meshgrid(torch.arange(self.height, dtype=torch.float64),
                              torch.arange(self.width, dtype=torch.float64), indexing="ij")
        rays = torch.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], torch.ones_like(u)], -1)
        self._rays = rays.reshape(-1, 3).to(**f32)
        center, half, yaw = self._box
        self._box_packed = torch.cat([center, half, torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]], 1)
        self._gamma = torch.linspace(0, 1, 4096, **f32) ** (1 / GAMMA)

    def __len__(self) -> int:
        return self.num_frames

    def _bounding_spheres(self) -> tuple[torch.Tensor, torch.Tensor]:
        """World centres (P, 3) and radii (P,) of all boxes, then cylinders, then spheres."""
        (bc, bh, _), (cb, cr, ch), (sc, sr) = self._box, self._cyl, self._sph
        centres = torch.cat([bc, cb + torch.stack([0 * ch, 0 * ch, ch / 2], 1), sc])
        radii = torch.cat([bh.norm(dim=1), (cr**2 + (ch / 2) ** 2).sqrt(), sr])
        return centres, radii

    def _band_planes(self, row0: int, row1: int) -> torch.Tensor:
        """(5, 3) inward camera-frame normals of the frustum through pixel rows row0..row1 (incl.)."""
        fx, fy, cx, cy = (float(self.K[0, 0]), float(self.K[1, 1]), float(self.K[0, 2]), float(self.K[1, 2]))
        planes = torch.tensor([[0.0, 0.0, 1.0], [fx, 0.0, cx + 1.0], [-fx, 0.0, self.width - cx],
                               [0.0, fy, cy - row0 + 1.0], [0.0, -fy, row1 + 1.0 - cy]], dtype=torch.float32)
        return (planes / planes.norm(dim=1, keepdim=True)).to(self.device)

    def _trace(
        self, origin: torch.Tensor, dirs: torch.Tensor, keep: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Shade rays against the primitives flagged in ``keep`` (bool over boxes, cylinders, spheres).

        Returns colour (N, 3) linear in [0, 1], depth (N,) and surface index (N,).
        """
        S = self.surfaces
        n_box, n_cyl = len(self._box[0]), len(self._cyl[0])
        box_keep = torch.nonzero(keep[:n_box])[:, 0]
        cyl_keep = torch.nonzero(keep[n_box : n_box + n_cyl])[:, 0]
        sph_keep = torch.nonzero(keep[n_box + n_cyl :])[:, 0]
        t, surface = intersect_room_interior(origin, dirs, self._room)
        t_box, box_index = intersect_boxes(origin, dirs, *(p[box_keep] for p in self._box))
        t_cyl, cyl_index = intersect_cylinders(origin, dirs, *(p[cyl_keep] for p in self._cyl))
        t_sph, sph_index = intersect_spheres(origin, dirs, *(p[sph_keep] for p in self._sph))
        box_index = box_keep[box_index.clamp_max(max(len(box_keep) - 1, 0))] if len(box_keep) else box_index
        cap = cyl_index >= len(cyl_keep)
        if len(cyl_keep):
            cyl_index = cyl_keep[cyl_index % len(cyl_keep)]
        cyl_surface = torch.where(cap, S.first_cap, S.first_cyl) + cyl_index
        sph_surface = S.first_sph + (sph_keep[sph_index] if len(sph_keep) else sph_index)
        for t_k, surface_k in ((t_box, -1), (t_cyl, cyl_surface), (t_sph, sph_surface)):
            closer = t_k < t
            surface = torch.where(closer, surface_k, surface)
            t = torch.where(closer, t_k, t)
        points = origin + t[:, None] * dirs
        surface = self._box_faces(points, box_index, surface)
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
            r = self._deco_rect
            inside = ((surface[None] == self._deco_host[:, None]) & (st[None, :, 0] >= r[:, 0:1])
                      & (st[None, :, 0] <= r[:, 1:2]) & (st[None, :, 1] >= r[:, 2:3]) & (st[None, :, 1] <= r[:, 3:4]))
            on_deco = inside.any(0)
            deco = (inside * torch.arange(len(r), device=r.device)[:, None]).sum(0)
            material = torch.where(on_deco, self._deco_material.index_select(0, deco), material)
            salt = torch.where(on_deco, 10_000 + deco, salt)
            st = torch.where(on_deco[:, None], st - self._deco_corner.index_select(0, deco), st)
        colour = albedo(st, material, S.materials, self.noise, salt) * self._irradiance(points, normal)
        return colour, t, surface

    def _box_faces(self, points: torch.Tensor, box_index: torch.Tensor, surface: torch.Tensor) -> torch.Tensor:
        """Replace the box marker -1 in ``surface`` by the index of the face that was hit."""
        on_box = surface < 0
        if not bool(on_box.any()):
            return surface
        p = self._box_packed.index_select(0, box_index)
        rel = points - p[:, 0:3]
        c, s = p[:, 6], p[:, 7]
        local = torch.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], 1)
        r = local.abs() / p[:, 3:6]
        x_wins = (r[:, 0] >= r[:, 1]) & (r[:, 0] >= r[:, 2])
        y_wins = ~x_wins & (r[:, 1] >= r[:, 2])
        axis = torch.where(x_wins, 0, torch.where(y_wins, 1, 2))
        coord = torch.where(x_wins, local[:, 0], torch.where(y_wins, local[:, 1], local[:, 2]))
        face = self.surfaces.first_box + 6 * box_index + 2 * axis + (coord > 0).long()
        return torch.where(on_box, face, surface)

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
        H, W = self.height, self.width
        centres, radii = self._bounding_spheres()
        centres_cam = (centres - origin) @ R
        rows = H if self.chunk is None else max(1, self.chunk // W)
        parts = []
        for row0 in range(0, H, rows):
            row1 = min(H, row0 + rows) - 1
            keep = (centres_cam @ self._band_planes(row0, row1).T > -radii[:, None]).all(1)
            parts.append(self._trace(origin, dirs[row0 * W : (row1 + 1) * W], keep))
        colour, depth, surface = (torch.cat(p) for p in zip(*parts))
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
    far = torch.nn.functional.max_pool2d(depth[None, None].float(), 3, stride=1, padding=1)[0, 0].double()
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
