"""Evaluation figures: small images are enlarged (never shrunk), titles sit above the image, colour
bars span the panel and run through the colour map, rows carry labels."""

import cv2
import numpy as np

from plnet_plugin.evaluation import figures


def test_panel_puts_the_title_above_an_enlarged_unchanged_image():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (96, 128, 3), dtype=np.uint8)
    out = figures.panel(image, "RGB")
    head = out.shape[0] - 2 * 96
    assert out.shape[1] == 256 and head > 10
    np.testing.assert_array_equal(out[head:], np.repeat(np.repeat(image, 2, 0), 2, 1))
    assert (out[:head] < 128).any() and (out[:head] == 255).mean() > 0.8  # dark text on white, over no pixel
    large = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    np.testing.assert_array_equal(figures.enlarge(large), large)


def test_colorbar_runs_from_low_to_high_colour_across_the_panel():
    bar = figures.colorbar(200, 1.0, 5.0, cv2.COLORMAP_TURBO, "depth (m)")
    assert bar.shape[1] == 200
    ends = figures.colorize(np.array([[0.0, 1.0]]), np.ones((1, 2), bool), 0.0, 1.0, cv2.COLORMAP_TURBO)[0]
    np.testing.assert_array_equal(bar[8, 10], ends[0])
    np.testing.assert_array_equal(bar[8, 189], ends[1])


def test_depth_figure_has_three_bars_and_labelled_rows_keep_the_strips():
    depth = np.linspace(1, 4, 96 * 128).reshape(96, 128)
    rgb = np.zeros((96, 128, 3), np.uint8)
    strip = figures.depth_figure(rgb, depth, depth, depth > 0)
    assert strip.shape[1] == 4 * 256 + 3 * figures.GAP and strip.shape[0] > 192 + 30
    # the RGB panel has no colour bar: white under it, colour under the three maps
    below = strip[-20:]
    assert (below[:, :256] == 255).all() and not (below[:, 256 + figures.GAP :] == 255).all()
    rows = figures.labelled_rows([strip, strip], [["baseline", "scene_0000"], ["PLNet", "scene_0000"]])
    label_w = rows.shape[1] - strip.shape[1]
    assert label_w > 20 and rows.shape[0] == 2 * strip.shape[0] + figures.GAP
    np.testing.assert_array_equal(rows[: strip.shape[0], label_w:], strip)
