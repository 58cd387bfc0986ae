"""Random indoor scenes from a seed: room, furniture, curved objects, decorations, lights.

A :class:`SceneLayout` is plain geometry in the z-up world (floor ``z = 0``, room
``[0, W] x [0, D] x [0, H]``), sampled by :func:`sample_layout` after the camera loop, so every
object keeps clear of the camera's path.  :mod:`.surfaces` turns it into the per-surface
tensors the renderer gathers from and lists its straight 3-D edges.

Surfaces and plane instances
    Every planar surface gets its own plane id (1..): the six room faces, the six faces of every
    box, the top cap of every cylinder.  Curved surfaces (cylinder sides, spheres) get id 0.
    Decorations (doors, windows, posters, rugs, ceiling light panels) are coplanar rectangles
    painted onto a wall, the floor or the ceiling: they change the albedo and create image lines, but they lie on the geometric plane of
    their host, so they carry the **host's** plane id.

>>> import numpy as np
>>> layout = sample_layout(np.random.default_rng(3), SceneConfig())
>>> bool(3.0 <= layout.room[0] <= 8.0 and 2.4 <= layout.room[2] <= 3.2)
True
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .materials import PRESETS, Material
from .trajectory import CAMERA_MOTIONS, Trajectory, TrajectoryConfig, sample_trajectory


@dataclass(frozen=True)
class SceneConfig:
    """Ranges scenes are sampled from (metres)."""

    room_size: tuple[float, float] = (3.0, 8.0)
    room_height: tuple[float, float] = (2.4, 3.2)
    furniture: tuple[int, int] = (3, 10)
    curved: tuple[int, int] = (0, 3)
    decorations: tuple[int, int] = (3, 9)
    lights: tuple[int, int] = (1, 3)
    ambient: tuple[float, float] = (0.3, 0.45)
    path_clearance: float = 0.45
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)


def scene_config(camera: str = "handheld") -> SceneConfig:
    """The default scene ranges with the camera-motion preset ``camera`` (:data:`CAMERA_MOTIONS`).

    The presets differ only in how the camera moves, not in the draws of the room, so a seed gives
    the same room, furniture and lights under every preset.

    >>> scene_config("walk").trajectory.heading
    'fixed'
    """
    if camera not in CAMERA_MOTIONS:
        raise ValueError(f"camera must be one of {tuple(CAMERA_MOTIONS)}, got {camera!r}")
    return SceneConfig(trajectory=CAMERA_MOTIONS[camera])


@dataclass
class SceneLayout:
    """The geometry and appearance of one room (numpy, world frame, metres)."""

    room: np.ndarray
    trajectory: Trajectory
    box_center: np.ndarray
    box_half: np.ndarray
    box_yaw: np.ndarray
    box_material: np.ndarray
    cyl_base: np.ndarray
    cyl_radius: np.ndarray
    cyl_height: np.ndarray
    cyl_material: np.ndarray
    sph_center: np.ndarray
    sph_radius: np.ndarray
    sph_material: np.ndarray
    room_material: np.ndarray
    deco_host: np.ndarray
    deco_rect: np.ndarray
    deco_material: np.ndarray
    light_pos: np.ndarray
    light_power: np.ndarray
    ambient: np.ndarray
    materials: list[Material]


#: furniture kind -> (footprint x range, footprint y range, height range, stands against a wall)
FURNITURE = {
    "table": ((0.8, 1.6), (0.6, 0.9), (0.72, 0.78), False),
    "cabinet": ((0.4, 1.2), (0.4, 0.6), (0.6, 2.0), True),
    "shelf": ((0.8, 1.6), (0.25, 0.4), (1.2, 2.2), True),
    "bed": ((1.9, 2.1), (0.9, 1.8), (0.4, 0.6), True),
    "low_box": ((0.4, 0.9), (0.4, 0.9), (0.3, 0.5), False),
}
FURNITURE_WEIGHTS = np.array([0.3, 0.3, 0.15, 0.1, 0.15])
FURNITURE_MATERIALS = {
    "table": ("wood_furniture", "laminate"),
    "cabinet": ("wood_furniture", "laminate"),
    "shelf": ("wood_furniture", "laminate"),
    "bed": ("fabric",),
    "low_box": ("fabric", "laminate", "wood_furniture"),
}


def _footprint(center: np.ndarray, half: np.ndarray, yaw: float) -> np.ndarray:
    """(4, 2) corners of a rotated rectangle."""
    c, s = np.cos(yaw), np.sin(yaw)
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    local = signs * half[:2]
    return center[:2] + local @ np.array([[c, s], [-s, c]])


def _overlap(a: np.ndarray, b: np.ndarray, margin: float) -> bool:
    """Separating-axis test for two convex quads (4, 2), each grown by ``margin``."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        axes = np.stack([-edges[:, 1], edges[:, 0]], 1)
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        pa, pb = a @ axes.T, b @ axes.T
        if np.any((pa.max(0) + margin < pb.min(0)) | (pb.max(0) + margin < pa.min(0))):
            return False
    return True


def _distance_to_box(points: np.ndarray, center: np.ndarray, half: np.ndarray, yaw: float) -> np.ndarray:
    """Horizontal distance of points (P, 2) to a rotated rectangle."""
    c, s = np.cos(yaw), np.sin(yaw)
    rel = points - center[:2]
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], 1)
    return np.linalg.norm(np.maximum(np.abs(local) - half[:2], 0), axis=1)


class _Placer:
    """Rejection sampler of object footprints clear of walls, each other and the camera loop."""

    def __init__(self, room: np.ndarray, path: np.ndarray, clearance: float):
        self.room, self.path, self.clearance = room, path, clearance
        self.footprints: list[np.ndarray] = []

    def fits(self, center: np.ndarray, half: np.ndarray, yaw: float) -> bool:
        corners = _footprint(center, half, yaw)
        if np.any(corners < 0.0) or np.any(corners > self.room[:2]):
            return False
        if _distance_to_box(self.path, center, half, yaw).min() < self.clearance:
            return False
        return not any(_overlap(corners, other, 0.05) for other in self.footprints)

    def add(self, center: np.ndarray, half: np.ndarray, yaw: float) -> None:
        self.footprints.append(_footprint(center, half, yaw))


def _material(rng: np.random.Generator, materials: list[Material], name: str) -> int:
    materials.append(PRESETS[name](rng))
    return len(materials) - 1


def _sample_furniture(rng, room, placer, materials, count):
    centers, halves, yaws, mats = [], [], [], []
    for _ in range(count):
        kind = list(FURNITURE)[rng.choice(len(FURNITURE), p=FURNITURE_WEIGHTS)]
        sx, sy, sz, wall = FURNITURE[kind]
        for _attempt in range(30):
            half = np.array([rng.uniform(*sx), rng.uniform(*sy), rng.uniform(*sz)]) / 2
            if wall:
                side = int(rng.integers(4))
                axis = side // 2
                yaw = (0.5 * np.pi if axis == 0 else 0.0) + (0.5 * np.pi if kind == "bed" else 0.0)
                extent = half[[1, 0]] if abs(np.sin(yaw)) > 0.5 else half[:2]
                pos = np.empty(2)
                pos[1 - axis] = rng.uniform(extent[1 - axis], max(extent[1 - axis], room[1 - axis] - extent[1 - axis]))
                pos[axis] = 0.02 + extent[axis] if side % 2 == 0 else room[axis] - 0.02 - extent[axis]
            else:
                yaw = float(rng.uniform(0, np.pi))
                pos = rng.uniform([0.0, 0.0], room[:2])
            center = np.array([pos[0], pos[1], half[2]])
            if placer.fits(center, half, yaw):
                break
        else:
            continue
        placer.add(center, half, yaw)
        mat = _material(rng, materials, str(rng.choice(FURNITURE_MATERIALS[kind])))
        if kind == "table":
            top = 0.02 + rng.uniform(0, 0.02)
            leg = rng.uniform(0.025, 0.04)
            centers.append([center[0], center[1], 2 * half[2] - top])
            halves.append([half[0], half[1], top])
            inset = half[:2] - leg - 0.03
            c, s = np.cos(yaw), np.sin(yaw)
            for sgn in ([-1, -1], [1, -1], [1, 1], [-1, 1]):
                lx, ly = np.array(sgn) * inset
                centers.append([center[0] + c * lx - s * ly, center[1] + s * lx + c * ly, half[2] - top])
                halves.append([leg, leg, half[2] - top])
            yaws.extend([yaw] * 5)
            mats.extend([mat] * 5)
        else:
            centers.append(center)
            halves.append(half)
            yaws.append(yaw)
            mats.append(mat)
    return (np.array(centers, dtype=np.float64).reshape(-1, 3), np.array(halves, dtype=np.float64).reshape(-1, 3),
            np.array(yaws, dtype=np.float64), np.array(mats, dtype=np.int64))


def _support_tops(centers, halves):
    """Boxes whose top can carry a small object: (index, top z) for boxes lower than 1.3 m."""
    tops = centers[:, 2] + halves[:, 2]
    big = (halves[:, 0] > 0.15) & (halves[:, 1] > 0.15) & (tops < 1.3)
    return np.nonzero(big)[0], tops


def _sample_curved(rng, room, placer, boxes, materials, count):
    cyl, sph = [], []
    centers, halves, yaws = boxes
    supports, tops = _support_tops(centers, halves)
    for _ in range(count):
        is_sphere = rng.random() < 0.5
        radius = rng.uniform(0.08, 0.2) if is_sphere else rng.uniform(0.06, 0.22)
        tall = 2 * radius if is_sphere else rng.uniform(0.15, 0.9)
        if len(supports) and rng.random() < 0.5:
            b = int(rng.choice(supports))
            c, s = np.cos(yaws[b]), np.sin(yaws[b])
            lx, ly = rng.uniform(-1, 1, 2) * np.maximum(halves[b, :2] - radius, 0)
            base = np.array([centers[b, 0] + c * lx - s * ly, centers[b, 1] + s * lx + c * ly, tops[b]])
            if tops[b] + tall > 1.3:
                continue
        else:
            half = np.array([radius, radius, tall / 2])
            base = None
            for _attempt in range(30):
                xy = rng.uniform([0.0, 0.0], room[:2])
                if placer.fits(np.array([xy[0], xy[1], 0.0]), half, 0.0):
                    base = np.array([xy[0], xy[1], 0.0])
                    placer.add(base, half, 0.0)
                    break
            if base is None:
                continue
        mat = _material(rng, materials, "plain")
        if is_sphere:
            sph.append((base + [0, 0, radius], radius, mat))
        else:
            cyl.append((base, radius, tall, mat))
    return cyl, sph


#: decoration kinds with their sampling weights; rugs lie on the floor, light panels on the
#: ceiling, the rest on a wall
DECORATIONS = (("door", 0.2), ("window", 0.2), ("poster", 0.4), ("rug", 0.2), ("light_panel", 0.2))
DECORATION_FACE = {"rug": 4, "light_panel": 5}


def room_face_frame(room: np.ndarray, face: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(origin, axis_s, axis_t, normal) of room face ``face`` (normal pointing into the room).

    Walls use s horizontal along the wall and t = height; floor and ceiling use s = x, t = y.
    """
    w, d, h = room
    frames = {
        0: ([0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 0]),
        1: ([w, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0]),
        2: ([0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 1, 0]),
        3: ([0, d, 0], [1, 0, 0], [0, 0, 1], [0, -1, 0]),
        4: ([0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]),
        5: ([0, 0, h], [1, 0, 0], [0, 1, 0], [0, 0, -1]),
    }
    return tuple(np.array(v, dtype=np.float64) for v in frames[face])


def _sample_decorations(rng, room, materials, count):
    hosts, rects, mats = [], [], []
    kinds = [k for k, _ in DECORATIONS]
    weights = np.array([w for _, w in DECORATIONS])
    for _ in range(count):
        kind = kinds[rng.choice(len(kinds), p=weights / weights.sum())]
        face = DECORATION_FACE.get(kind, int(rng.integers(4)))
        extent_s = room[1] if face < 2 else room[0]
        extent_t = room[1] if face >= 4 else room[2]
        if kind == "door":
            size = np.array([rng.uniform(0.8, 0.95), rng.uniform(2.0, 2.15)])
            lo_t = 0.0
        elif kind == "window":
            size = np.array([rng.uniform(0.9, 1.6), rng.uniform(1.0, 1.4)])
            lo_t = rng.uniform(0.8, 1.0)
        elif kind == "poster":
            size = rng.uniform(0.3, 1.0, 2)
            lo_t = rng.uniform(1.1, 1.8) - size[1] / 2
        elif kind == "light_panel":
            size = np.array([0.6, 0.6]) if rng.random() < 0.5 else np.array([1.2, 0.3])[:: rng.choice([-1, 1])]
            lo_t = rng.uniform(0.3, max(0.31, extent_t - size[1] - 0.3))
        else:
            size = np.array([rng.uniform(1.0, 2.5), rng.uniform(0.8, 2.0)])
            lo_t = rng.uniform(0.2, max(0.21, extent_t - size[1] - 0.2))
        if size[0] > extent_s - 0.4 or lo_t + size[1] > extent_t - 0.15:
            continue
        lo_s = rng.uniform(0.2, extent_s - size[0] - 0.2)
        rect = np.array([lo_s, lo_s + size[0], lo_t, lo_t + size[1]])
        clash = any(h == face and r[0] < rect[1] + 0.1 and rect[0] < r[1] + 0.1 and r[2] < rect[3] + 0.1
                    and rect[2] < r[3] + 0.1 for h, r in zip(hosts, rects))
        if clash:
            continue
        hosts.append(face)
        rects.append(rect)
        mats.append(_material(rng, materials, "carpet" if kind == "rug" else kind))
    return np.array(hosts, dtype=np.int64), np.array(rects, dtype=np.float64).reshape(-1, 4), np.array(mats, dtype=np.int64)


def sample_layout(rng: np.random.Generator, config: SceneConfig) -> SceneLayout:
    """Sample a room, its camera loop and its contents from ``rng``."""
    room = np.array([rng.uniform(*config.room_size), rng.uniform(*config.room_size), rng.uniform(*config.room_height)])
    trajectory = sample_trajectory(rng, tuple(room), config.trajectory)
    path = trajectory.loop_points(np.linspace(0, 2 * np.pi, 512))
    placer = _Placer(room, path, config.path_clearance)
    materials: list[Material] = []
    wall = _material(rng, materials, "paint")
    ceiling = _material(rng, materials, "paint")
    floor = _material(rng, materials, str(rng.choice(["wood_planks", "tiles", "carpet"], p=[0.5, 0.3, 0.2])))
    room_material = np.array([wall, wall, wall, wall, floor, ceiling], dtype=np.int64)
    if rng.random() < 0.3:
        room_material[int(rng.integers(4))] = _material(rng, materials, "paint")
    n_furniture = int(rng.integers(config.furniture[0], config.furniture[1] + 1))
    centers, halves, yaws, box_mats = _sample_furniture(rng, room, placer, materials, n_furniture)
    n_curved = int(rng.integers(config.curved[0], config.curved[1] + 1))
    cyl, sph = _sample_curved(rng, room, placer, (centers, halves, yaws), materials, n_curved)
    n_deco = int(rng.integers(config.decorations[0], config.decorations[1] + 1))
    deco_host, deco_rect, deco_mat = _sample_decorations(rng, room, materials, n_deco)
    n_lights = int(rng.integers(config.lights[0], config.lights[1] + 1))
    light_pos = np.stack([rng.uniform(0.2, 0.8, n_lights) * room[0], rng.uniform(0.2, 0.8, n_lights) * room[1],
                          np.full(n_lights, room[2] - 0.25)], 1)
    warmth = rng.uniform(0.0, 0.15, (n_lights, 1))
    light_power = (1.6 / n_lights) * rng.uniform(0.8, 1.2, (n_lights, 1)) * (1 + warmth * np.array([1.0, 0.0, -1.0]))
    ambient = rng.uniform(*config.ambient) * np.array([1.0, 1.0, 1.02])
    return SceneLayout(
        room=room, trajectory=trajectory, box_center=centers, box_half=halves, box_yaw=yaws, box_material=box_mats,
        cyl_base=np.array([c[0] for c in cyl]).reshape(-1, 3), cyl_radius=np.array([c[1] for c in cyl]),
        cyl_height=np.array([c[2] for c in cyl]), cyl_material=np.array([c[3] for c in cyl], dtype=np.int64),
        sph_center=np.array([s[0] for s in sph]).reshape(-1, 3), sph_radius=np.array([s[1] for s in sph]),
        sph_material=np.array([s[2] for s in sph], dtype=np.int64), room_material=room_material,
        deco_host=deco_host, deco_rect=deco_rect, deco_material=deco_mat, light_pos=light_pos,
        light_power=light_power, ambient=ambient, materials=materials,
    )
