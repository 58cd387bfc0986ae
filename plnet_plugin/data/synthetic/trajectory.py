"""Smooth handheld camera trajectories that walk a loop through a room and look around.

The camera centre follows a closed, wobbly loop around the room centre at walking speed, keeping
``wall_clearance`` from the walls (furniture is later placed clear of the whole loop, so the
camera never enters an object).  The heading looks towards the loop centre and across the room
(so a view holds walls, floor, corners and furniture at 1-8 m) and sweeps far left and right; pitch looks slightly down; small sinusoidal
shake in position and angle imitates a hand.  Everything is a smooth function of time, so
consecutive frames differ by a small, well-conditioned baseline.

Poses are camera-to-world (4, 4) in the z-up world of :mod:`.primitives`; the camera frame is
OpenCV's (x right, y down, z forward).

>>> import numpy as np
>>> traj = sample_trajectory(np.random.default_rng(0), room=(5.0, 4.0, 2.8))
>>> poses = traj.poses(np.arange(4))
>>> poses.shape
(4, 4, 4)
>>> bool(np.allclose(poses[:, :3, :3] @ poses[:, :3, :3].transpose(0, 2, 1), np.eye(3)))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrajectoryConfig:
    """Ranges the handheld trajectory is sampled from (lengths in metres, angles in degrees)."""

    fps: float = 30.0
    speed: tuple[float, float] = (0.3, 0.5)
    height: tuple[float, float] = (1.2, 1.8)
    wall_clearance: float = 0.7
    yaw_sweep: tuple[float, float] = (60.0, 140.0)
    sweep_period: tuple[float, float] = (8.0, 16.0)
    pitch: tuple[float, float] = (-25.0, -5.0)
    pitch_sweep: float = 8.0
    roll: float = 2.0
    shake_position: float = 0.003
    shake_angle: float = 0.4
    heading: str = "inward"


#: where the camera looks while it walks the loop
HEADINGS = ("inward", "fixed")

#: camera-motion presets of the renderer (``SyntheticScene(camera=...)``, ``plnet synth --camera``)
CAMERA_MOTIONS: dict[str, TrajectoryConfig] = {
    # a slow walk that keeps turning to face the loop's centre and sweeps far left and right
    "handheld": TrajectoryConfig(),
    # a walk at walking pace with a steady heading and a gentle look-around
    "walk": TrajectoryConfig(speed=(0.8, 1.2), yaw_sweep=(30.0, 60.0), sweep_period=(10.0, 20.0),
                             pitch_sweep=4.0, roll=1.0, shake_angle=0.2, heading="fixed"),
}


def _look_rotation(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(F, 3, 3) camera-to-world rotations: columns are camera x (right), y (down), z (forward)."""
    forward = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)], -1)
    right0 = np.stack([np.sin(yaw), -np.cos(yaw), np.zeros_like(yaw)], -1)
    down0 = np.cross(forward, right0)
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    right = c * right0 + s * down0
    down = np.cross(forward, right)
    return np.stack([right, down, forward], axis=-1)


def _sines(t: np.ndarray, amp: np.ndarray, freq: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Sum over components of amp * sin(2 pi freq t + phase); t (F,), parameters (..., K)."""
    return (amp[..., None] * np.sin(2 * np.pi * freq[..., None] * t + phase[..., None])).sum(-2)


@dataclass(frozen=True)
class Trajectory:
    """A sampled handheld trajectory; :meth:`poses` evaluates it at frame indices."""

    centre: np.ndarray
    radius: np.ndarray
    wobble: np.ndarray
    direction: float
    speed: float
    fps: float
    height: float
    sweep: np.ndarray
    pitch0: float
    pitch_sweep: np.ndarray
    roll: np.ndarray
    shake_pos: np.ndarray
    shake_ang: np.ndarray
    table_theta: np.ndarray
    table_length: np.ndarray
    heading: str = "inward"

    def loop_points(self, theta: np.ndarray) -> np.ndarray:
        """(T, 2) horizontal positions of the loop at angles ``theta``."""
        k = np.arange(2, 2 + self.wobble.shape[0])
        scale = 1 + (self.wobble[:, 0:1] * np.sin(k[:, None] * theta + self.wobble[:, 1:2])).sum(0)
        return self.centre + np.stack([self.radius[0] * np.cos(theta), self.radius[1] * np.sin(theta)], -1) * scale[:, None]

    def positions(self, frames: np.ndarray) -> np.ndarray:
        """(F, 3) camera centres at frame indices ``frames``."""
        t = np.asarray(frames, dtype=np.float64) / self.fps
        arc = self.speed * t
        period = self.table_length[-1]
        theta = np.interp(np.mod(arc, period), self.table_length, self.table_theta) + 2 * np.pi * np.floor(arc / period)
        xy = self.loop_points(self.direction * theta)
        z = np.full_like(t, self.height) + 0.04 * np.sin(2 * np.pi * t / 7.0)
        shake = _sines(t, *self.shake_pos)
        return np.concatenate([xy, z[:, None]], -1) + shake.T

    def poses(self, frames: np.ndarray) -> np.ndarray:
        """(F, 4, 4) float64 camera-to-world poses at frame indices ``frames``."""
        frames = np.asarray(frames, dtype=np.float64)
        t = frames / self.fps
        pos = self.positions(frames)
        if self.heading == "inward":
            base = np.arctan2(self.centre[1] - pos[:, 1], self.centre[0] - pos[:, 0])
        else:  # the inward direction seen from the start of the loop, for the whole walk
            start = self.positions(np.zeros(1))[0]
            base = np.full_like(t, np.arctan2(self.centre[1] - start[1], self.centre[0] - start[0]))
        shake = _sines(t, *self.shake_ang)
        yaw = base + _sines(t, *self.sweep) + shake[0]
        pitch = self.pitch0 + _sines(t, *self.pitch_sweep) + shake[1]
        roll = _sines(t, *self.roll) + shake[2]
        out = np.tile(np.eye(4), (len(frames), 1, 1))
        out[:, :3, :3] = _look_rotation(yaw, pitch, roll)
        out[:, :3, 3] = pos
        return out


def sample_trajectory(
    rng: np.random.Generator, room: tuple[float, float, float], config: TrajectoryConfig = TrajectoryConfig()
) -> Trajectory:
    """Sample a handheld trajectory inside a room of extent ``room`` (x, y, z) metres.

    The loop stays at least ``config.wall_clearance`` from every wall; the eye height stays in
    ``config.height``.
    """
    if config.heading not in HEADINGS:
        raise ValueError(f"heading must be one of {HEADINGS}, got {config.heading!r}")
    width, depth, height = room
    clear = config.wall_clearance
    if min(width, depth) < 2 * clear + 0.4:
        raise ValueError(f"room must be wider than {2 * clear + 0.4:.2f} m for the trajectory, got {room}")
    half = np.array([width, depth]) / 2
    offset = rng.uniform(-0.15, 0.15, 2) * (half - clear)
    wobble = np.stack([rng.uniform(0.0, 0.08, 2), rng.uniform(0, 2 * np.pi, 2)], -1)
    max_scale = 1 + wobble[:, 0].sum()
    radius = (half - clear - np.abs(offset)) / max_scale * rng.uniform(0.55, 1.0, 2)
    deg = np.pi / 180
    top = min(config.height[1], height - 0.5) - 0.05
    eye = rng.uniform(config.height[0] + 0.05, max(top, config.height[0] + 0.05))
    draft = Trajectory(
        centre=half + offset, radius=radius, wobble=wobble, direction=float(rng.choice([-1.0, 1.0])),
        speed=float(rng.uniform(*config.speed)), fps=config.fps, height=float(eye),
        sweep=np.stack([rng.uniform(*config.yaw_sweep, 2) * deg / 2, 1 / rng.uniform(*config.sweep_period, 2),
                        rng.uniform(0, 2 * np.pi, 2)]),
        pitch0=float(rng.uniform(*config.pitch) * deg),
        pitch_sweep=np.stack([[config.pitch_sweep * deg], 1 / rng.uniform(5.0, 11.0, 1), rng.uniform(0, 2 * np.pi, 1)]),
        roll=np.stack([[config.roll * deg], 1 / rng.uniform(4.0, 9.0, 1), rng.uniform(0, 2 * np.pi, 1)]),
        shake_pos=np.stack([rng.uniform(0.3, 1.0, (3, 3)) * config.shake_position, rng.uniform(0.7, 2.5, (3, 3)),
                            rng.uniform(0, 2 * np.pi, (3, 3))]),
        shake_ang=np.stack([rng.uniform(0.3, 1.0, (3, 3)) * config.shake_angle * deg, rng.uniform(0.5, 2.0, (3, 3)),
                            rng.uniform(0, 2 * np.pi, (3, 3))]),
        table_theta=np.zeros(1), table_length=np.zeros(1), heading=config.heading,
    )
    theta = np.linspace(0, 2 * np.pi, 4097)
    pts = draft.loop_points(draft.direction * theta)
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return Trajectory(**{**draft.__dict__, "table_theta": theta, "table_length": length})
