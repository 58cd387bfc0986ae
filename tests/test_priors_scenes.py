"""The room pictures of :mod:`plnet_plugin.experiments.room_images`: deterministic, regions and edges agree."""

import numpy as np

from plnet_plugin.experiments.room_images import region_overlap, room_image


def test_region_overlap_known_values():
    a = np.array([[1, 1, 2, 2]])
    assert region_overlap(a, a) == 1.0
    assert region_overlap(a, np.array([[1, 1, 1, 1]])) == 0.5  # each half has IoU 1/2 with the whole
    assert region_overlap(a, np.zeros_like(a)) == 0.0


def test_room_image_is_deterministic_and_consistent():
    a, surfaces_a, edges_a = room_image(3)
    b, _, edges_b = room_image(3)
    assert a.dtype == np.uint8 and a.shape == (288, 384, 3)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(edges_a, edges_b)
    assert not np.array_equal(a, room_image(4)[0])
    # room shell: 8 interior edges (4 image-corner diagonals, 4 back-wall sides); window: 4;
    # box: at least the front bottom, the front/top boundary and the top face's back side
    assert 15 <= edges_a.shape[0] <= 17
    # pixels just either side of the middle of every edge belong to different surfaces
    middle = (edges_a[:, :2] + edges_a[:, 2:]) / 2
    direction = edges_a[:, 2:] - edges_a[:, :2]
    normal = np.stack([-direction[:, 1], direction[:, 0]], 1) / np.hypot(*direction.T)[:, None]
    one = np.round(middle + 2 * normal).astype(int)
    two = np.round(middle - 2 * normal).astype(int)
    assert (surfaces_a[one[:, 1], one[:, 0]] != surfaces_a[two[:, 1], two[:, 0]]).all()
