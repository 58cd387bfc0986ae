"""The tiny training runs the trainer tests share: a 64x64 video of a camera sliding past a
textured wall, and a config of a few steps on it (the ``video`` fixture is in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from plnet_plugin.baseline.config import TrainConfig

HEIGHT, WIDTH = 64, 64
FOCAL = 40.0


def write_tiny_video(root: Path, frames: int = 8, shift: int = 2, seed: int = 0) -> Path:
    """A one-scene video in the design layout: a camera sliding sideways past a textured wall.

    The wall is fronto-parallel, so each frame is the previous one shifted by ``shift`` pixels:
    a real (if simple) structure-from-motion signal. Returns ``root``.
    """
    rng = np.random.default_rng(seed)
    wide = WIDTH + shift * frames
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (HEIGHT, wide, 3)).astype(np.float32), (0, 0), 1.5)
    texture = np.clip((texture - texture.mean()) * 3 + 128, 0, 255).astype(np.uint8)
    scene = root / "train" / "scene_000"
    (scene / "rgb").mkdir(parents=True)
    for i in range(frames):
        cv2.imwrite(str(scene / "rgb" / f"{i:06d}.png"), texture[:, i * shift : i * shift + WIDTH, ::-1])
    cx, cy = (WIDTH - 1) / 2, (HEIGHT - 1) / 2
    (scene / "intrinsics.txt").write_text(f"{FOCAL} {FOCAL} {cx} {cy} {WIDTH} {HEIGHT}\n")
    return root


def tiny_config(tmp_path: Path, data: Path, **overrides) -> TrainConfig:
    """A few steps on ``data`` at 64x64. The pose network's motion is used as it is
    (``pose_refine=0``): the loss terms are checked against their functions, and the refinement,
    which adds ``L_pose``, has its own tests."""
    values = {
        "dataset": "synthetic", "data": str(data), "height": HEIGHT, "width": WIDTH, "frame_step": 1, "batch_size": 2,
        "max_steps": 4, "out": str(tmp_path / "run"), "progress": False, "save_every": 100, "log_every": 1,
        "augment": True, "method": "baseline", "seed": 0, "device": "cpu", "prior_warmup": 0, "pose_refine": 0,
    }
    values.update(overrides)
    return TrainConfig(**values)


def weights(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}
