"""The embedded synthetic indoor video generator (issue 3).

``SyntheticScene(seed, height, width, num_frames).render(i)`` renders one frame in memory;
``write_synthetic_dataset`` writes whole splits in the on-disk sequence layout of the design
document.  See ``docs/synthetic.md``.
"""

from .render import SyntheticScene, nyu_intrinsics, visible_segments
from .scene import SceneConfig
from .trajectory import TrajectoryConfig
from .writer import TEST_SEED_OFFSET, scene_seed, write_synthetic_dataset

__all__ = [
    "TEST_SEED_OFFSET",
    "SceneConfig",
    "SyntheticScene",
    "TrajectoryConfig",
    "nyu_intrinsics",
    "scene_seed",
    "visible_segments",
    "write_synthetic_dataset",
]
