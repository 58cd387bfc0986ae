"""Augmentation of sample dicts: flip geometry, colour jitter, seeding per (seed, epoch, index)."""

from __future__ import annotations

import pytest
import torch
import torchvision.transforms.v2.functional as TF

from plnet_plugin.data.augment import (
    AugmentConfig,
    ColorJitterParams,
    SampleAugmentation,
    adjust_hue,
    augmentation_generator,
    color_jitter,
    flip_sample,
    sample_jitter_params,
)


def _project(K: torch.Tensor, X: torch.Tensor) -> torch.Tensor:
    x = K @ X
    return x[:2] / x[2]


def _sample(height: int = 12, width: int = 16, frames: int = 3) -> dict:
    g = torch.Generator().manual_seed(3)
    labels = torch.zeros(height, width, dtype=torch.int64)
    labels[:, : width // 4] = 1
    labels[2:5, width // 2 :] = 2
    return {
        "color": torch.rand(frames, 3, height, width, generator=g),
        "K": torch.tensor([[20.0, 0.0, 6.3], [0.0, 21.0, 5.1], [0.0, 0.0, 1.0]]),
        "depth_gt": torch.rand(1, height, width, generator=g),
        "plane_labels": labels,
        "line_labels": labels.flip(0),
        "offsets": torch.tensor([-1, 1]),
        "pose_gt": torch.eye(4).repeat(frames, 1, 1),
        "index": 0,
        "flipped": False,
    }


def test_generator_depends_only_on_seed_epoch_index():
    keys = [(s, e, i) for s in (0, 1) for e in (0, 1) for i in (0, 1, 2)]
    draws = {k: torch.rand(4, generator=augmentation_generator(*k)) for k in keys}
    again = torch.rand(4, generator=augmentation_generator(1, 0, 2))
    assert torch.equal(draws[(1, 0, 2)], again)
    values = torch.stack(list(draws.values()))
    assert torch.unique(values[:, 0]).numel() == len(draws)


@pytest.mark.parametrize("bad", [{"seed": -1}, {"epoch": 1.5}, {"index": -3}])
def test_generator_rejects_bad_arguments(bad):
    args = {"seed": 0, "epoch": 0, "index": 0, **bad}
    with pytest.raises(ValueError, match=next(iter(bad))):
        augmentation_generator(**args)


def test_flip_maps_projection_of_mirrored_point():
    sample = _sample()
    K = sample["K"].clone()
    width = sample["color"].shape[-1]
    X = torch.tensor([0.31, -0.12, 2.5])
    u, v = _project(K, X)
    flip_sample(sample)
    u_f, v_f = _project(sample["K"], X * torch.tensor([-1.0, 1.0, 1.0]))
    assert torch.allclose(torch.stack([u_f, v_f]), torch.stack([width - 1 - u, v]), atol=1e-5)


def test_flip_moves_every_pixel_map_and_is_an_involution():
    original = _sample()
    sample = flip_sample({k: v.clone() if isinstance(v, torch.Tensor) else v for k, v in original.items()})
    assert sample["flipped"]
    for key in ("color", "depth_gt", "plane_labels", "line_labels"):
        assert torch.equal(sample[key], original[key].flip(-1)), key
    assert torch.equal(sample["offsets"], original["offsets"])
    # pixel (v, u) of the flipped maps is pixel (v, W-1-u) of the original
    assert sample["plane_labels"][3, -1] == original["plane_labels"][3, 0] == 1
    back = flip_sample(sample)
    assert not back["flipped"]
    for key in ("color", "K", "depth_gt", "plane_labels", "pose_gt"):
        assert torch.equal(back[key], original[key]), key


def test_flip_mirrors_lines_and_poses_consistently():
    width = 16
    sample = _sample(width=width)
    p3d = torch.tensor([[[0.2, 0.1, 2.0], [-0.4, 0.3, 3.0]]])
    p2d = torch.stack([_project(sample["K"], p) for p in p3d[0]])[None]
    sample["lines"] = {"p2d": p2d, "p3d": p3d}
    angle = torch.tensor(0.3)
    pose = torch.eye(4)
    pose[:3, :3] = torch.tensor([[angle.cos(), 0, angle.sin()], [0, 1, 0], [-angle.sin(), 0, angle.cos()]])
    pose[:3, 3] = torch.tensor([0.5, -0.2, 1.0])
    sample["pose_gt"] = pose.repeat(3, 1, 1)
    X_cam = torch.tensor([0.3, 0.2, 2.0, 1.0])
    X_world = pose @ X_cam
    flip_sample(sample)
    reprojected = torch.stack([_project(sample["K"], p) for p in sample["lines"]["p3d"][0]])
    assert torch.allclose(reprojected, sample["lines"]["p2d"][0], atol=1e-4)
    assert torch.allclose(sample["lines"]["p2d"][0, :, 0], width - 1 - p2d[0, :, 0])
    mirror = torch.tensor([-1.0, 1.0, 1.0, 1.0])
    flipped_pose = sample["pose_gt"][0]
    assert torch.allclose(torch.linalg.det(flipped_pose[:3, :3]), torch.tensor(1.0), atol=1e-6)
    # the mirrored camera point lands on the mirrored world point
    assert torch.allclose(flipped_pose @ (mirror * X_cam), mirror * X_world, atol=1e-6)


def test_flip_requires_color():
    with pytest.raises(ValueError, match="color"):
        flip_sample({"K": torch.eye(3)})


def test_color_jitter_matches_torchvision_and_is_the_same_for_all_frames():
    frame = torch.rand(3, 10, 12, generator=torch.Generator().manual_seed(0))
    params = ColorJitterParams(brightness=1.15, contrast=0.85, saturation=1.1, hue=0.07, order=(3, 0, 2, 1))
    out = color_jitter(frame.expand(3, 3, 10, 12), params)
    assert torch.equal(out[0], out[1]) and torch.equal(out[1], out[2])
    expected = TF.adjust_contrast(
        TF.adjust_saturation(TF.adjust_brightness(TF.adjust_hue(frame, 0.07), 1.15), 1.1), 0.85
    )
    assert torch.allclose(out[0], expected, atol=1e-5)
    assert out.min() >= 0 and out.max() <= 1


@pytest.mark.parametrize("hue", [-0.5, -0.1, 0.0, 0.03, 0.1, 0.5])
def test_adjust_hue_equals_torchvision(hue):
    images = torch.rand(2, 3, 3, 9, 11, generator=torch.Generator().manual_seed(1))
    images[0, 0, :, :2] = 0.4  # grey pixels: hue undefined, must stay grey
    images[1, 1, 0] = 1.0
    out = adjust_hue(images, hue)
    assert out.shape == images.shape and out.dtype == images.dtype
    assert torch.allclose(out, TF.adjust_hue(images, hue), atol=1e-5)
    assert torch.allclose(out[0, 0, :, :2], torch.tensor(0.4), atol=1e-6)
    with pytest.raises(ValueError, match="hue"):
        adjust_hue(images, 0.7)


def test_color_jitter_rejects_non_rgb():
    with pytest.raises(ValueError, match="images"):
        color_jitter(torch.rand(2, 4, 5, 5), ColorJitterParams(1, 1, 1, 0, (0, 1, 2, 3)))


def test_jitter_parameters_stay_in_configured_ranges():
    config = AugmentConfig(jitter_prob=1.0)
    drawn = [sample_jitter_params(config, augmentation_generator(0, 0, i)) for i in range(200)]
    assert all(p is not None for p in drawn)
    for name, (low, high) in (("brightness", config.brightness), ("contrast", config.contrast),
                              ("saturation", config.saturation), ("hue", config.hue)):
        values = torch.tensor([getattr(p, name) for p in drawn])
        assert values.min() >= low and values.max() <= high, name
        assert values.max() - values.min() > 0.8 * (high - low), name
    assert all(sorted(p.order) == [0, 1, 2, 3] for p in drawn)
    assert len({p.order for p in drawn}) > 10


def test_probabilities_are_honoured():
    aug = SampleAugmentation()
    outcomes = [aug(_sample(4, 6), augmentation_generator(5, 0, i)) for i in range(400)]
    flip_rate = sum(s["flipped"] for s in outcomes) / len(outcomes)
    jitter_rate = sum(s["color_aug"] is not s["color"] for s in outcomes) / len(outcomes)
    assert 0.42 < flip_rate < 0.58
    assert 0.42 < jitter_rate < 0.58
    never = SampleAugmentation(AugmentConfig(flip_prob=0.0, jitter_prob=0.0))
    s = never(_sample(), augmentation_generator(0, 0, 0))
    assert not s["flipped"] and s["color_aug"] is s["color"]


def test_augmentation_only_jitters_color_aug_and_is_reproducible():
    aug = SampleAugmentation(AugmentConfig(flip_prob=1.0, jitter_prob=1.0))
    original = _sample()
    a = aug(dict(original), augmentation_generator(1, 2, 3))
    b = aug(dict(original), augmentation_generator(1, 2, 3))
    c = aug(dict(original), augmentation_generator(1, 2, 4))
    assert torch.equal(a["color"], original["color"].flip(-1))
    assert not torch.allclose(a["color_aug"], a["color"])
    assert torch.equal(a["color_aug"], b["color_aug"])
    assert not torch.equal(a["color_aug"], c["color_aug"])


@pytest.mark.parametrize(
    "kwargs, name",
    [({"flip_prob": 1.5}, "flip_prob"), ({"brightness": (1.2, 0.8)}, "brightness"), ({"hue": (-0.7, 0.1)}, "hue")],
)
def test_config_rejects_bad_values(kwargs, name):
    with pytest.raises(ValueError, match=name):
        AugmentConfig(**kwargs)


def test_docstring_examples():
    import doctest

    import plnet_plugin.data.augment as module

    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
