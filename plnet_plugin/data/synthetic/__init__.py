"""The embedded synthetic indoor video generator.

``SyntheticScene(seed, height, width, num_frames).render(i)`` renders one frame in memory;
``write_synthetic_dataset`` writes whole splits in the on-disk sequence layout every reader
understands (``plan_synthetic_dataset`` says what it would keep, resume and render). See
``docs/synthetic.md``.
"""

from .render import SyntheticScene, nyu_intrinsics, visible_segments
from .scene import SceneConfig, scene_config
from .trajectory import CAMERA_MOTIONS, TrajectoryConfig
from .writer import (
    TEST_SEED_OFFSET,
    DatasetMismatchError,
    plan_synthetic_dataset,
    scene_seed,
    write_synthetic_dataset,
)

__all__ = [
    "CAMERA_MOTIONS",
    "TEST_SEED_OFFSET",
    "DatasetMismatchError",
    "SceneConfig",
    "SyntheticScene",
    "TrajectoryConfig",
    "nyu_intrinsics",
    "plan_synthetic_dataset",
    "scene_config",
    "scene_seed",
    "visible_segments",
    "write_synthetic_dataset",
]
