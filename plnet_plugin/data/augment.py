"""Training augmentation of a sample dict: horizontal flip and colour jitter (PLNet defaults).

The flip mirrors *everything* that lives on the pixel grid: the frames, the ground-truth maps,
and every integer label map a ``prepare`` callable added (any tensor whose last two dimensions
are the sample's (H, W)), together with the intrinsics (cx -> W - 1 - cx in pixels), the
ground-truth 3-D lines (X -> -X, u -> W - 1 - u) and the camera-to-world poses (S T S with
S = diag(-1, 1, 1, 1)). Colour jitter is drawn once per sample and applied identically to all
frames, and only to ``color_aug``: the photometric loss compares un-jittered ``color``.

Randomness never comes from a global RNG. :func:`augmentation_generator` derives a
``torch.Generator`` from ``(seed, epoch, index)``, so a sample is augmented the same way in
any DataLoader worker, in any process, and after a resume.

Example:
    >>> import torch
    >>> sample = {"color": torch.rand(3, 3, 8, 10), "K": torch.tensor(
    ...     [[50.0, 0, 4.0], [0, 50.0, 4.0], [0, 0, 1]])}
    >>> out = SampleAugmentation(AugmentConfig(flip_prob=1.0))(sample, augmentation_generator(0, 0, 7))
    >>> out["flipped"], float(out["K"][0, 2])
    (True, 5.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torchvision.transforms.v2.functional as TF

__all__ = [
    "AugmentConfig",
    "ColorJitterParams",
    "SampleAugmentation",
    "adjust_hue",
    "augmentation_generator",
    "color_jitter",
    "flip_sample",
    "sample_jitter_params",
]

#: keys of the sample dict that are never treated as pixel maps by :func:`flip_sample`
_NON_MAP_KEYS = ("K", "offsets", "crop_box", "pose_gt", "lines", "index", "image_path", "flipped")


@dataclass(frozen=True)
class AugmentConfig:
    """Augmentation settings; the defaults are PLNet's (and Monodepth2's).

    Attributes:
        flip_prob: probability of a horizontal flip of the whole sample (0.5).
        jitter_prob: probability of colour jitter on ``color_aug`` (0.5).
        brightness: range of the brightness factor (0.8, 1.2).
        contrast: range of the contrast factor (0.8, 1.2).
        saturation: range of the saturation factor (0.8, 1.2).
        hue: range of the hue shift, in turns of the colour wheel (-0.1, 0.1).
    """

    flip_prob: float = 0.5
    jitter_prob: float = 0.5
    brightness: tuple[float, float] = (0.8, 1.2)
    contrast: tuple[float, float] = (0.8, 1.2)
    saturation: tuple[float, float] = (0.8, 1.2)
    hue: tuple[float, float] = (-0.1, 0.1)

    def __post_init__(self) -> None:
        for name in ("flip_prob", "jitter_prob"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value}")
        for name in ("brightness", "contrast", "saturation"):
            low, high = getattr(self, name)
            if not 0.0 <= low <= high:
                raise ValueError(f"{name} must be a range 0 <= low <= high, got {(low, high)}")
        low, high = self.hue
        if not -0.5 <= low <= high <= 0.5:
            raise ValueError(f"hue must be a range -0.5 <= low <= high <= 0.5, got {(low, high)}")


@dataclass(frozen=True)
class ColorJitterParams:
    """One draw of colour jitter: factors, hue shift and the order of the four operations.

    ``order`` is a permutation of (0, 1, 2, 3) = (brightness, contrast, saturation, hue), applied
    left to right, as in ``torchvision.transforms.ColorJitter``.
    """

    brightness: float
    contrast: float
    saturation: float
    hue: float
    order: tuple[int, ...]


def augmentation_generator(seed: int, epoch: int, index: int) -> torch.Generator:
    """A CPU ``torch.Generator`` seeded from ``(seed, epoch, index)`` alone.

    The three integers are mixed with ``numpy.random.SeedSequence``, so neighbouring indices or
    epochs give unrelated streams, and the result does not depend on the process, the DataLoader
    worker or anything drawn before.

    Args:
        seed: base seed of the run (>= 0).
        epoch: training epoch (>= 0).
        index: dataset index of the sample (>= 0).

    Returns:
        a seeded ``torch.Generator`` on the CPU.

    Example:
        >>> a = torch.rand(2, generator=augmentation_generator(0, 1, 5))
        >>> b = torch.rand(2, generator=augmentation_generator(0, 1, 5))
        >>> bool(torch.equal(a, b))
        True
    """
    for name, value in (("seed", seed), ("epoch", epoch), ("index", index)):
        if int(value) != value or value < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    state = np.random.SeedSequence([int(seed), int(epoch), int(index)]).generate_state(1, np.uint64)
    return torch.Generator().manual_seed(int(state[0]))


def _uniform(u: torch.Tensor, bounds: tuple[float, float]) -> float:
    return float(bounds[0] + (bounds[1] - bounds[0]) * u)


def sample_jitter_params(config: AugmentConfig, generator: torch.Generator) -> ColorJitterParams | None:
    """Draw whether to jitter and, if so, the jitter parameters.

    Always consumes the same number of random values from ``generator``.

    Args:
        config: the augmentation settings.
        generator: CPU generator, e.g. from :func:`augmentation_generator`.

    Returns:
        the parameters, or ``None`` when no jitter is applied (probability 1 - ``jitter_prob``).
    """
    u = torch.rand(5, generator=generator, dtype=torch.float64)
    order = tuple(int(i) for i in torch.randperm(4, generator=generator))
    if u[0] >= config.jitter_prob:
        return None
    return ColorJitterParams(
        brightness=_uniform(u[1], config.brightness),
        contrast=_uniform(u[2], config.contrast),
        saturation=_uniform(u[3], config.saturation),
        hue=_uniform(u[4], config.hue),
        order=order,
    )


def adjust_hue(images: torch.Tensor, hue: float) -> torch.Tensor:
    """Rotate the hue of RGB images by ``hue`` turns (``torchvision``'s ``adjust_hue`` semantics).

    On the CPU the HSV round trip runs in OpenCV on all images at once (one tall image), about
    5x faster than ``torchvision.transforms.v2.functional.adjust_hue`` at 192x256 and equal to
    it within 2e-6; hue is the costliest jitter op of a loader worker. The CPU path is not
    differentiable (augmentation needs no gradient). Other devices use torchvision.

    Args:
        images: float (..., 3, H, W) in [0, 1].
        hue: shift in [-0.5, 0.5] turns of the colour wheel.

    Returns:
        float (..., 3, H, W) in [0, 1], same device and dtype.

    Example:
        >>> red = torch.zeros(3, 1, 1); red[0] = 1.0
        >>> adjust_hue(red, 1 / 3).flatten().round(decimals=4).tolist()   # red -> green
        [0.0, 1.0, 0.0]
    """
    if not -0.5 <= hue <= 0.5:
        raise ValueError(f"hue must be in [-0.5, 0.5], got {hue}")
    if images.device.type != "cpu":
        return TF.adjust_hue(images, hue)
    shape, (height, width) = images.shape, images.shape[-2:]
    hwc = images.detach().reshape(-1, 3, height, width).permute(0, 2, 3, 1).to(torch.float32)
    hsv = cv2.cvtColor(hwc.contiguous().numpy().reshape(-1, width, 3), cv2.COLOR_RGB2HSV)
    hsv[..., 0] = np.mod(hsv[..., 0] + 360.0 * hue, 360.0)
    rgb = torch.from_numpy(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)).reshape(-1, height, width, 3)
    return rgb.permute(0, 3, 1, 2).reshape(shape).clamp_(0.0, 1.0).to(images.dtype)


def color_jitter(images: torch.Tensor, params: ColorJitterParams) -> torch.Tensor:
    """Apply one colour jitter to every image of a stack (torchvision functional ops).

    Args:
        images: float (..., 3, H, W) in [0, 1]; all leading images get the same parameters
            (contrast uses each image's own mean grey level, as torchvision does).
        params: the jitter to apply.

    Returns:
        float (..., 3, H, W) in [0, 1].

    Example:
        >>> p = ColorJitterParams(1.1, 1.0, 1.0, 0.0, (0, 1, 2, 3))
        >>> color_jitter(torch.full((2, 3, 4, 4), 0.5), p)[0, 0, 0, 0].item()
        0.550000011920929
    """
    if images.ndim < 3 or images.shape[-3] != 3 or not images.is_floating_point():
        raise ValueError(f"images must be float (..., 3, H, W), got {tuple(images.shape)} {images.dtype}")
    operations = (
        lambda x: TF.adjust_brightness(x, params.brightness),
        lambda x: TF.adjust_contrast(x, params.contrast),
        lambda x: TF.adjust_saturation(x, params.saturation),
        lambda x: adjust_hue(x, params.hue),
    )
    for i in params.order:
        images = operations[i](images)
    return images


def flip_sample(sample: dict) -> dict:
    """Mirror a sample horizontally, in place, and return it.

    Flips along the last axis every tensor whose last two dimensions are ``sample["color"]``'s
    (H, W) (frames, ``color_aug``, ``depth_gt``, ``plane_gt``, ``line_gt``, ``plane_labels``,
    ``line_labels`` and any map a ``prepare`` callable added); maps K's principal point
    cx -> W - 1 - cx; mirrors ``lines`` (``p2d`` u -> W - 1 - u, ``p3d`` X -> -X) and ``pose_gt``
    (camera-to-world T -> S T S, S = diag(-1, 1, 1, 1)); toggles ``sample["flipped"]``.

    Only pixel-attached maps may be flipped this way: anything computed from K (rays, for
    instance) must be computed from the flipped ``sample["K"]`` after augmentation.

    Args:
        sample: a sample dict as described in ``docs/architecture.md``; needs ``color`` (..., H, W).

    Returns:
        the same dict.
    """
    if "color" not in sample or sample["color"].ndim < 3:
        raise ValueError("sample must hold 'color' as a (F, 3, H, W) tensor")
    height, width = sample["color"].shape[-2:]
    for key, value in sample.items():
        if key in _NON_MAP_KEYS or not isinstance(value, torch.Tensor) or value.ndim < 2:
            continue
        if tuple(value.shape[-2:]) == (height, width):
            sample[key] = value.flip(-1)
    if "K" in sample:
        K = sample["K"].clone()
        K[..., 0, 2] = width - 1 - K[..., 0, 2]
        sample["K"] = K
    if "lines" in sample:
        lines = dict(sample["lines"])
        lines["p2d"] = lines["p2d"].clone()
        lines["p2d"][..., 0] = width - 1 - lines["p2d"][..., 0]
        lines["p3d"] = lines["p3d"].clone()
        lines["p3d"][..., 0] = -lines["p3d"][..., 0]
        sample["lines"] = lines
    if "pose_gt" in sample:
        mirror = torch.tensor([-1.0, 1.0, 1.0, 1.0], dtype=sample["pose_gt"].dtype)
        sample["pose_gt"] = mirror[:, None] * sample["pose_gt"] * mirror[None, :]
    sample["flipped"] = not sample.get("flipped", False)
    return sample


class SampleAugmentation:
    """Flip (p = 0.5) and colour jitter (p = 0.5) of a sample dict, PLNet's training augmentation.

    Called by the dataset readers after loading, resizing and ``prepare``. Sets
    ``sample["color_aug"]`` (the jittered frames, or ``color`` itself when no jitter is drawn)
    and ``sample["flipped"]``.

    Args:
        config: the settings; defaults are the paper's.

    Example:
        >>> aug = SampleAugmentation()
        >>> s = aug({"color": torch.rand(3, 3, 6, 8), "K": torch.eye(3)}, augmentation_generator(0, 0, 0))
        >>> s["color_aug"].shape
        torch.Size([3, 3, 6, 8])
    """

    def __init__(self, config: AugmentConfig | None = None) -> None:
        self.config = config or AugmentConfig()

    def __call__(self, sample: dict, generator: torch.Generator) -> dict:
        """Augment ``sample`` in place with draws from ``generator`` and return it."""
        flip = bool(torch.rand(1, generator=generator, dtype=torch.float64) < self.config.flip_prob)
        params = sample_jitter_params(self.config, generator)
        sample.setdefault("flipped", False)
        if flip:
            sample.pop("color_aug", None)
            flip_sample(sample)
        sample["color_aug"] = sample["color"] if params is None else color_jitter(sample["color"], params)
        return sample

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config})"
