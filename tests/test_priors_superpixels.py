"""Plane prior: extract_superpixels known answers, area threshold, scikit-image cross-check."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from plnet_plugin.experiments.room_images import region_overlap, room_image

import plnet_plugin as pp
from plnet_plugin.priors.superpixels import relabel_by_area


def quadrants(height=288, width=384, noise=1.5, seed=0):
    """Four flat quadrants of distinct colours with light noise, and their ids 0..3."""
    rng = np.random.default_rng(seed)
    ids = (np.arange(height)[:, None] >= height // 2) * 2 + (np.arange(width)[None, :] >= width // 2)
    colours = np.array([[200, 60, 60], [60, 200, 60], [60, 60, 200], [190, 190, 60]], np.float64)
    rgb = colours[ids] + rng.normal(0, noise, (height, width, 3))
    return np.clip(rgb, 0, 255).astype(np.uint8), ids


def test_flat_regions_are_found_and_sorted_by_area():
    rgb, ids = quadrants()
    labels = pp.extract_superpixels(rgb)
    assert labels.dtype == np.int32 and labels.shape == ids.shape
    assert sorted(np.unique(labels[labels > 0]).tolist()) == [1, 2, 3, 4]
    # each quadrant, away from the 2-px blurred boundary, is exactly one label, all different
    inner = np.ones_like(ids, bool)
    inner[142:146, :] = inner[:, 190:194] = False
    mapping = {q: np.unique(labels[inner & (ids == q)]) for q in range(4)}
    assert all(m.size == 1 and m[0] > 0 for m in mapping.values())
    assert len({int(m[0]) for m in mapping.values()}) == 4
    # labels are ordered by decreasing area
    areas = np.bincount(labels.ravel())[1:]
    assert (np.diff(areas) <= 0).all()
    # the region of pixel (0, 0) (the segmenter's label 0) is kept
    assert labels[0, 0] > 0


def _squares(scale):
    """Grey image with a 30x30 and a 36x36 square (sizes times ``scale``), at 384x288 times scale."""
    rgb = np.full((288 * scale, 384 * scale, 3), 128, np.uint8)
    rgb[40 * scale:70 * scale, 40 * scale:70 * scale] = (230, 30, 30)
    rgb[150 * scale:186 * scale, 200 * scale:236 * scale] = (30, 30, 230)
    return rgb


@pytest.mark.parametrize("scale", [1, 2])
def test_area_threshold_scales_with_image_area(scale):
    # at 384x288 the threshold is 1000 px: 900 px dropped, 1296 px kept; at 768x576 it is 4000 px
    # and the squares (3600 and 5184 px) get the same decisions
    rgb = _squares(scale)
    labels = pp.extract_superpixels(rgb)
    assert labels[55 * scale, 55 * scale] == 0
    assert labels[168 * scale, 218 * scale] > 0
    assert labels[5, 5] == 1  # background: the largest region, containing pixel (0, 0)


def test_fixed_pixel_count_is_dropped_at_higher_resolution():
    rgb = np.full((576, 768, 3), 128, np.uint8)
    rgb[300:336, 400:436] = (30, 30, 230)  # 1296 px: kept at 384x288, below 4000 at 768x576
    assert pp.extract_superpixels(rgb)[318, 418] == 0
    assert pp.extract_superpixels(rgb, reference_area=768 * 576)[318, 418] > 0


def test_relabel_by_area_keeps_label_zero_region_and_breaks_ties_by_id():
    segments = np.array([[0, 0, 1, 1], [2, 2, 3, 3]])
    np.testing.assert_array_equal(relabel_by_area(segments, 1), [[1, 1, 2, 2], [3, 3, 4, 4]])
    np.testing.assert_array_equal(relabel_by_area(segments, 2), np.zeros((2, 4)))


@pytest.mark.parametrize("seed, noise", [(0, 2.0), (1, 6.0), (2, 6.0)])
def test_region_statistics_match_scikit_image(seed, noise):
    skimage_segmentation = pytest.importorskip("skimage.segmentation")
    rgb, _, _ = room_image(seed, noise=noise)
    ours = pp.extract_superpixels(rgb)
    reference = relabel_by_area(skimage_segmentation.felzenszwalb(rgb, scale=100, sigma=0.5, min_size=50), 1000)
    assert abs(int(ours.max()) - int(reference.max())) <= 2
    assert abs((ours > 0).mean() - (reference > 0).mean()) < 0.05
    assert region_overlap(reference, ours) > 0.8 and region_overlap(ours, reference) > 0.8


def test_room_surfaces_become_regions():
    rgb, surfaces, _ = room_image(4)
    labels = pp.extract_superpixels(rgb)
    # each big flat-shaded surface (walls, ceiling, back wall) is covered mostly by one region
    for surface in (0, 2, 3, 4):
        inside = labels[surfaces == surface]
        assert np.bincount(inside).max() / inside.size > 0.9


@pytest.mark.parametrize(
    "image, match",
    [
        (np.zeros((20, 20, 3), np.float32), "dtype uint8"),
        (np.zeros((20, 20), np.uint8), r"shape \(H, W, 3\)"),
        (np.zeros((20, 20, 4), np.uint8), r"shape \(H, W, 3\)"),
        ([[0, 0, 0]], "numpy array"),
    ],
)
def test_bad_images_raise(image, match):
    with pytest.raises(ValueError, match=f"rgb_uint8.*{match}"):
        pp.extract_superpixels(image)


@pytest.mark.parametrize("kwargs, name", [({"k": 0}, "k"), ({"min_size": 0}, "min_size"), ({"min_area": -1}, "min_area"),
                                          ({"sigma": -1.0}, "sigma"), ({"reference_area": 0}, "reference_area")])
def test_bad_parameters_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        pp.extract_superpixels(np.zeros((20, 20, 3), np.uint8), **kwargs)


def test_pixels_follow_image_not_channel_order():
    rgb, _ = quadrants(seed=3)
    np.testing.assert_array_equal(pp.extract_superpixels(rgb), pp.extract_superpixels(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)))
