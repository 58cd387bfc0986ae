"""Line prior: LSD detection of known edges and the finite-segment rasteriser."""

from __future__ import annotations

import functools

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plnet_plugin.experiments.room_images import room_image

import plnet_plugin as pp
import plnet_plugin.priors.lines as lines_module
from plnet_plugin.priors.lines import create_line_detector, detect_segments


def point_segment_distance(px, py, segment):
    """Distance of points to one finite segment (brute force, float64)."""
    x1, y1, x2, y2 = np.asarray(segment, np.float64)
    bx, by = x2 - x1, y2 - y1
    length2 = bx * bx + by * by
    t = np.zeros_like(px, np.float64) if length2 == 0 else np.clip(((px - x1) * bx + (py - y1) * by) / length2, 0, 1)
    return np.hypot(px - x1 - t * bx, py - y1 - t * by)


def dense_rasterize(segments, height, width, distance):
    """Reference: every pixel against every segment; longest wins, ties to the lower index."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    segments = np.asarray(segments, np.float64).reshape(-1, 4)
    lengths = np.hypot(segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1])
    labels = np.zeros((height, width), np.int32)
    for i in np.argsort(-lengths, kind="stable")[::-1]:
        labels[point_segment_distance(xx, yy, segments[i]) < distance] = i + 1
    return labels


# Picture with a known horizontal, vertical and oblique step edge: a grey rectangle and a triangle.
RECT = (60, 50, 180, 150)  # x0, y0, x1, y1 of the filled pixel block (inclusive)
TRIANGLE = np.array([[230, 240], [360, 40], [360, 240]])


def edges_picture():
    rgb = np.full((288, 384, 3), 40, np.uint8)
    x0, y0, x1, y1 = RECT
    rgb[y0:y1 + 1, x0:x1 + 1] = 200
    cv2.fillPoly(rgb, [TRIANGLE.astype(np.int32)], (200, 200, 200))
    # the block's boundaries lie half a pixel outside its outer pixel centres
    known = {
        "horizontal": (x0 - 0.5, y0 - 0.5, x1 + 0.5, y0 - 0.5),
        "vertical": (x0 - 0.5, y0 - 0.5, x0 - 0.5, y1 + 0.5),
        "oblique": (230.0, 240.0, 360.0, 40.0),
    }
    return rgb, known


def test_horizontal_vertical_and_oblique_edges_are_found_with_their_pixels():
    rgb, known = edges_picture()
    labels, segments = pp.extract_lines(rgb)
    assert labels.dtype == np.int32 and labels.shape == (288, 384)
    assert segments.dtype == np.float32 and segments.shape[1] == 4
    lengths = np.hypot(segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1])
    assert (np.diff(lengths) <= 1e-4).all(), "segments must be sorted longest first"
    assert (lengths > 0.1 * np.hypot(288, 384)).all()
    yy, xx = np.mgrid[0:288, 0:384].astype(np.float64)
    for name, edge in known.items():
        # a detected segment lies on the known edge (both endpoints within 1 px) and spans it
        ends = np.stack([point_segment_distance(segments[:, 0], segments[:, 1], edge),
                         point_segment_distance(segments[:, 2], segments[:, 3], edge)], 1)
        match = np.flatnonzero((ends < 1.0).all(1))
        assert match.size >= 1, f"{name} edge not found in {segments}"
        i = match[np.argmax(lengths[match])]
        edge_length = np.hypot(edge[2] - edge[0], edge[3] - edge[1])
        assert lengths[i] > 0.9 * edge_length, name
        mine = labels == i + 1
        # its pixels: all within 1 px of the finite segment (so none beyond its endpoints) ...
        assert point_segment_distance(xx[mine], yy[mine], segments[i]).max() < 1.0
        # ... and about two pixels per unit length (a band of width 2 around the segment)
        assert 1.6 * lengths[i] < mine.sum() < 2.6 * lengths[i] + 8, name
    # nothing is labelled farther than 1 px from its segment
    for i in range(segments.shape[0]):
        mine = labels == i + 1
        if mine.any():
            assert point_segment_distance(xx[mine], yy[mine], segments[i]).max() < 1.0


@pytest.mark.parametrize("scale", [1.0, 0.8, 0.5])
def test_lsd_positions_are_corrected_for_its_working_scale(scale):
    gray = np.zeros((288, 384), np.uint8)
    gray[:, 200:] = 200  # step edge at x = 199.5 (between pixel centres 199 and 200)
    segments = detect_segments(gray, scale=scale)
    assert segments.shape[0] == 1
    np.testing.assert_allclose(segments[0, [0, 2]], 199.5, atol=0.15)


def _whole_diagonals(seed, **kwargs):
    """How many of a room's four image-corner-to-back-wall edges come out as one segment
    spanning most (> 60 %) of the edge."""
    rgb, _, edges = room_image(seed)
    _, segments = pp.extract_lines(rgb, **kwargs)
    lengths = np.hypot(segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1])
    found = 0
    for edge in edges[(edges[:, 0] != edges[:, 2]) & (edges[:, 1] != edges[:, 3])][:4]:
        ends = np.stack([point_segment_distance(segments[:, 0], segments[:, 1], edge),
                         point_segment_distance(segments[:, 2], segments[:, 3], edge)], 1)
        on_edge = (ends < 2.0).all(1)
        found += bool(on_edge.any() and lengths[on_edge].max() > 0.6 * np.hypot(edge[2] - edge[0], edge[3] - edge[1]))
    return found


def test_oblique_room_edges_survive_at_the_default_scale_better_than_at_scale_one():
    # some diagonals have almost no grey-level contrast, so not all 16 can be found
    default = sum(_whole_diagonals(seed) for seed in range(4))
    scale_one = sum(_whole_diagonals(seed, scale=1.0) for seed in range(4))
    assert default >= 10 and default > scale_one


def test_rasterize_matches_dense_reference_with_overlaps_and_clipping():
    rng = np.random.default_rng(7)
    segments = rng.uniform([-15, -15, -15, -15], [95, 75, 95, 75], size=(40, 4))
    segments[0] = [5, 5, 5, 5]  # a point
    segments[1] = [10, 20, 50, 20]  # horizontal
    segments[2] = [30, 3, 30, 50]  # vertical, crossing the horizontal one
    segments[3] = [200, 200, 300, 300]  # outside the image
    for distance in (0.5, 1.0, 2.3):
        np.testing.assert_array_equal(pp.rasterize_segments(segments, 60, 80, distance), dense_rasterize(segments, 60, 80, distance))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-10, 50, allow_nan=False)] * 4), min_size=1, max_size=6),
       st.floats(0.3, 3.0))
def test_rasterize_property_matches_dense_reference(segments, distance):
    np.testing.assert_array_equal(pp.rasterize_segments(segments, 30, 40, distance), dense_rasterize(segments, 30, 40, distance))


def test_overlap_goes_to_the_longer_segment_and_ids_stay_consistent():
    short, long_, outside = [20, 10, 20, 30], [5, 20, 60, 20], [100, 100, 120, 100]
    labels = pp.rasterize_segments([short, long_, outside], 40, 70)
    assert labels[20, 20] == 2  # crossing pixel: the longer (second) segment
    assert labels[12, 20] == 1 and labels[20, 50] == 2
    assert set(np.unique(labels).tolist()) == {0, 1, 2}  # the outside segment has no pixel, id 3 unused


def test_end_caps_stop_at_distance():
    # on pixel centres with distance 1 the band is one pixel wide: distance exactly 1 is excluded
    labels = pp.rasterize_segments([[10.0, 10.0, 30.0, 10.0]], 21, 41, distance=1.0)
    assert labels[10, 10:31].all() and not labels[10, 9] and not labels[10, 31]
    assert not labels[9].any() and not labels[11].any()
    wide = pp.rasterize_segments([[10.0, 10.0, 30.0, 10.0]], 21, 41, distance=2.5)
    assert wide[10, 8:33].all() and not wide[10, 7] and not wide[10, 33]
    assert wide[8, 10:31].all() and not wide[7].any()
    assert wide[8, 9] and not wide[8, 8]  # corner of the cap: hypot(1, 2) < 2.5 < hypot(2, 2)


def test_empty_inputs():
    assert not pp.rasterize_segments(np.zeros((0, 4)), 5, 6).any()
    labels, segments = pp.extract_lines(np.full((64, 64, 3), 90, np.uint8))
    assert segments.shape == (0, 4) and segments.dtype == np.float32 and not labels.any()


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: pp.extract_lines(np.zeros((20, 20), np.uint8)), "rgb_uint8"),
        (lambda: pp.extract_lines(np.zeros((20, 20, 3), np.int16)), "rgb_uint8"),
        (lambda: pp.extract_lines(np.zeros((20, 20, 3), np.uint8), distance=0), "distance"),
        (lambda: pp.extract_lines(np.zeros((20, 20, 3), np.uint8), min_length_ratio=1.5), "min_length_ratio"),
        (lambda: pp.extract_lines(np.zeros((20, 20, 3), np.uint8), scale=0), "scale"),
        (lambda: pp.extract_lines(np.zeros((20, 20, 3), np.uint8), refine="best"), "refine"),
        (lambda: pp.rasterize_segments(np.zeros((3, 3)), 5, 5), "segments"),
        (lambda: pp.rasterize_segments([[0, 0, np.nan, 1]], 5, 5), "segments"),
        (lambda: pp.rasterize_segments([[0, 0, 1, 1]], 0, 5), "height and width"),
        (lambda: pp.rasterize_segments([[0, 0, 1, 1]], 5, 5, distance=-1), "distance"),
    ],
)
def test_bad_inputs_raise(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_missing_detector_error_names_both_places(monkeypatch):
    monkeypatch.setattr(lines_module, "_lsd_factory", functools.cache(lines_module._lsd_factory.__wrapped__))
    monkeypatch.delattr(cv2, "createLineSegmentDetector")
    if hasattr(cv2, "ximgproc"):
        monkeypatch.delattr(cv2.ximgproc, "createLineSegmentDetector", raising=False)
    with pytest.raises(RuntimeError, match=r"cv2\.createLineSegmentDetector.*cv2\.ximgproc"):
        create_line_detector()
