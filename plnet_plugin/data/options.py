"""What every training reader shares: :class:`ClipOptions`, the clip and sample settings.

The readers (``SequenceDataset``, ``SyntheticIndoor``, ``NYUDepthV2Train``, ``FolderVideo``)
differ in how they find frames and intrinsics; how a target frame becomes a sample (output size,
which source frames, augmentation, the ``prepare`` callable, the seed) is one
:class:`ClipOptions`, passed whole (``options=``) or as keyword fields, and each reader supplies
only its own defaults (NYU: 288x384, frame step 10; the synthetic set: ``SYNTHETIC_FRAME_STEP``).

Example:
    >>> ClipOptions(frames=5, frame_step=10).source_offsets()
    (-20, -10, 10, 20)
    >>> ClipOptions(offsets=(-6, 6)).source_offsets(), ClipOptions(offsets=(-6, 6)).num_frames
    ((-6, 6), 3)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

from plnet_plugin.data.augment import AugmentConfig

__all__ = ["ClipOptions", "frame_offsets"]


def frame_offsets(frames: int, frame_step: int) -> tuple[int, ...]:
    """Source-frame offsets for a clip of ``frames`` frames centred on the target.

    Args:
        frames: clip length, odd and >= 1 (1 = the target alone, 3, 5, ...).
        frame_step: spacing between consecutive clip frames, in frame numbers (>= 1).

    Returns:
        the offsets in the sample order: ``(-k, k)`` for 3 frames, ``(-2k, -k, k, 2k)`` for 5.

    Example:
        >>> frame_offsets(5, 10)
        (-20, -10, 10, 20)
    """
    if frames < 1 or frames % 2 == 0:
        raise ValueError(f"frames must be an odd number >= 1, got {frames}")
    if frame_step < 1:
        raise ValueError(f"frame_step must be >= 1, got {frame_step}")
    half = frames // 2
    return tuple(o * frame_step for o in range(-half, half + 1) if o != 0)


@dataclass(frozen=True)
class ClipOptions:
    """How a training reader turns a target frame into a sample.

    Attributes:
        height, width: output size; ``None`` (both): the reader's default (NYU 288x384), else the
            (cropped) stored size.
        frames: clip length, odd (1, 3 or 5): sources at :func:`frame_offsets` ``(frames, k)``.
        frame_step: k, the spacing of the clip's frames in frame numbers; ``None``: the reader's
            default (1; NYU 10; the synthetic set ``SYNTHETIC_FRAME_STEP``).
        offsets: the source offsets themselves, in frame numbers and sample order (non-zero,
            distinct); overrides ``frames`` and ``frame_step`` (e.g. Monodepth2's frame ids
            ``0 -2 2`` at k = 5 are ``(-10, 10)``). ``None``: from ``frames`` and ``frame_step``.
        augment: ``False``, ``True`` (PLNet's flip + colour jitter) or an :class:`AugmentConfig`.
        prepare: ``prepare(sample)`` called after loading and resizing, before augmentation; it
            may add (H, W) integer maps (they are flipped with the images).
        seed: base seed of the augmentation (with the epoch and the index).
    """

    height: int | None = None
    width: int | None = None
    frames: int = 3
    frame_step: int | None = None
    offsets: tuple[int, ...] | None = None
    augment: bool | AugmentConfig = False
    prepare: Callable[[dict], None] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if (self.height is None) != (self.width is None):
            raise ValueError(f"height and width must be given together, got height={self.height}, width={self.width}")
        if self.height is not None and (self.height < 1 or self.width < 1):
            raise ValueError(f"height and width must be positive, got {self.height}x{self.width}")
        if self.prepare is not None and not callable(self.prepare):
            raise ValueError(f"prepare must be callable or None, got {type(self.prepare).__name__}")
        if not isinstance(self.augment, (bool, AugmentConfig)):
            raise ValueError(f"augment must be a bool or an AugmentConfig, got {type(self.augment).__name__}")
        if self.offsets is not None:
            offsets = tuple(int(o) for o in self.offsets)
            if 0 in offsets or len(set(offsets)) != len(offsets):
                raise ValueError(f"offsets must be distinct and non-zero, got {offsets}")
            object.__setattr__(self, "offsets", offsets)
        else:
            frame_offsets(self.frames, 1 if self.frame_step is None else self.frame_step)

    @classmethod
    def of(cls, options: ClipOptions | None = None, **fields) -> ClipOptions:
        """``options`` (default: all defaults) with ``fields`` replaced: how a reader takes both forms.

        Example:
            >>> ClipOptions.of(ClipOptions(frames=5), seed=3).seed
            3
        """
        base = cls() if options is None else options
        if not isinstance(base, cls):
            raise ValueError(f"options must be a ClipOptions, got {type(base).__name__}")
        names = {field.name for field in dataclasses.fields(cls)}
        unknown = sorted(set(fields) - names)
        if unknown:
            raise TypeError(f"unknown reader option(s) {unknown}; ClipOptions has {sorted(names)}")
        return dataclasses.replace(base, **fields)

    def source_offsets(self, default_frame_step: int = 1) -> tuple[int, ...]:
        """The source offsets of a clip: ``offsets``, else :func:`frame_offsets` ``(frames, k)``."""
        if self.offsets is not None:
            return self.offsets
        return frame_offsets(self.frames, default_frame_step if self.frame_step is None else self.frame_step)

    @property
    def num_frames(self) -> int:
        """Frames per sample: the target and its sources."""
        return self.frames if self.offsets is None else 1 + len(self.offsets)
