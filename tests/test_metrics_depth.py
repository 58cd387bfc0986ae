"""Depth metrics against hand computations (the metrics of PLNet's Tab. 1)."""

import math

import numpy as np
import pytest
import torch

from plnet_plugin import metrics
from plnet_plugin.metrics import DepthMetricAccumulator, depth_errors_per_image, resize_depth


def test_perfect_prediction_scores_zero_error_and_full_accuracy():
    gt = torch.rand(3, 6, 7, dtype=torch.float64) * 5 + 0.5
    m = metrics.depth_metrics(gt, gt)
    for name in ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10"):
        assert m[name] == pytest.approx(0.0, abs=1e-12)
    assert m["a1"] == m["a2"] == m["a3"] == 1.0
    assert m["scale_ratio_median"] == pytest.approx(1.0)
    assert m["num_images"] == 3


def test_errors_match_hand_computation_without_scaling():
    gt = torch.tensor([[1.0, 2.0], [4.0, 8.0]])
    pred = torch.tensor([[1.0, 1.0], [4.0, 4.0]])
    m = metrics.depth_metrics(pred, gt, median_scaling=False)
    assert m["abs_rel"] == pytest.approx((0 + 0.5 + 0 + 0.5) / 4)
    assert m["sq_rel"] == pytest.approx((0 + 1 / 2 + 0 + 16 / 8) / 4)
    assert m["rmse"] == pytest.approx(math.sqrt((0 + 1 + 0 + 16) / 4))
    assert m["rmse_log"] == pytest.approx(math.log(2) / math.sqrt(2))
    assert m["log10"] == pytest.approx(math.log10(2) / 2)
    # ratios 1, 2, 1, 2: 2 > 1.25^3 = 1.953
    assert (m["a1"], m["a2"], m["a3"]) == (0.5, 0.5, 0.5)


def test_median_scaling_uses_the_mean_of_the_middle_values_for_even_counts():
    gt = torch.tensor([[1.0, 2.0, 3.0, 4.0]])
    pred = torch.ones(1, 4)
    errors = depth_errors_per_image(pred, gt)
    assert errors["scale_ratio"].item() == pytest.approx(2.5)  # median(gt) = 2.5, median(pred) = 1
    expected_abs_rel = np.mean(np.abs(np.array([1, 2, 3, 4]) - 2.5) / np.array([1, 2, 3, 4]))
    assert errors["abs_rel"].item() == pytest.approx(expected_abs_rel)


def test_scale_invariance_under_median_scaling():
    gt = torch.rand(2, 5, 5, dtype=torch.float64) * 4 + 1
    pred = gt * (1 + 0.1 * torch.randn(2, 5, 5, dtype=torch.float64)).clamp(0.5, 1.5)
    a = metrics.depth_metrics(pred, gt)
    b = metrics.depth_metrics(pred * 7.0, gt)
    for name in metrics.DEPTH_METRIC_NAMES:
        assert a[name] == pytest.approx(b[name], rel=1e-9, abs=1e-12)


def test_prediction_is_clamped_after_scaling():
    gt = torch.tensor([[5.0, 5.0]])
    pred = torch.tensor([[20.0, 20.0]])
    m = metrics.depth_metrics(pred, gt, median_scaling=False, min_depth=0.01, max_depth=10.0)
    assert m["abs_rel"] == pytest.approx(1.0)  # clamped to 10, |5 - 10| / 5


def test_invalid_ground_truth_and_mask_exclude_pixels():
    gt = torch.tensor([[2.0, 2.0, 0.0, 12.0]])
    pred = torch.tensor([[2.0, 2.0, 100.0, 0.001]])
    assert metrics.depth_metrics(pred, gt, median_scaling=False)["abs_rel"] == pytest.approx(0.0)
    gt2 = torch.tensor([[2.0, 2.0, 2.0]])
    pred2 = torch.tensor([[2.0, 2.0, 9.0]])
    mask = torch.tensor([[True, True, False]])
    assert metrics.depth_metrics(pred2, gt2, mask=mask, median_scaling=False)["abs_rel"] == pytest.approx(0.0)
    assert metrics.depth_metrics(pred2, gt2, median_scaling=False)["abs_rel"] == pytest.approx(3.5 / 3)


def test_dataset_mean_is_over_images_not_pixels_and_accepts_numpy_and_channel_dim():
    gt = np.full((2, 1, 4, 4), 2.0)
    pred = gt.copy()
    pred[0, 0, 0, 0] = 4.0  # one wrong pixel in image 0: abs_rel 1 / 16 there
    mask = np.ones((2, 1, 4, 4), dtype=bool)
    mask[1] = False
    mask[1, 0, 0, 0] = True  # image 1 scores a single, correct pixel
    m = metrics.depth_metrics(pred, gt, mask=mask, median_scaling=False)
    assert m["abs_rel"] == pytest.approx((1 / 16 + 0) / 2)


def test_images_without_valid_pixels_are_skipped_and_counted():
    gt = torch.stack([torch.full((3, 3), 2.0), torch.zeros(3, 3)])
    m = metrics.depth_metrics(gt.clone() + 0.0, gt)
    assert m["num_images"] == 1 and m["num_skipped"] == 1
    assert m["abs_rel"] == pytest.approx(0.0)


def test_accumulator_equals_single_batch_call():
    gt = torch.rand(4, 6, 6, dtype=torch.float64) + 1
    pred = gt + 0.2 * torch.rand(4, 6, 6, dtype=torch.float64)
    acc = DepthMetricAccumulator()
    rows = acc.update(pred[:1], gt[:1]) + acc.update(pred[1:], gt[1:])
    assert len(rows) == 4 and set(metrics.DEPTH_METRIC_NAMES) <= set(rows[0])
    whole = metrics.depth_metrics(pred, gt)
    for name in metrics.DEPTH_METRIC_NAMES:
        assert acc.compute()[name] == pytest.approx(whole[name], rel=1e-12)


def test_bad_input_raises_value_error():
    with pytest.raises(ValueError, match="pred"):
        metrics.depth_metrics(torch.ones(2, 3), torch.ones(3, 2))
    with pytest.raises(ValueError, match="min_depth"):
        metrics.depth_metrics(torch.ones(2, 2), torch.ones(2, 2), min_depth=5.0, max_depth=1.0)
    with pytest.raises(ValueError, match="shape"):
        metrics.depth_metrics(torch.ones(2, 2, 2, 2, 2), torch.ones(2, 2, 2, 2, 2))


def test_resize_depth_interpolates_inverse_depth():
    depth = torch.tensor([[[[1.0, 4.0]]]])
    out = resize_depth(depth, 1, 4)
    # align_corners=False: samples at x = -0.25, 0.25, 0.75, 1.25 of the source grid, edges clamped
    inverse = torch.tensor([1.0, 0.25 * 0.25 + 0.75 * 1.0, 0.75 * 0.25 + 0.25 * 1.0, 0.25])
    torch.testing.assert_close(out.flatten(), 1.0 / inverse)
    torch.testing.assert_close(resize_depth(torch.full((1, 1, 2, 3), 3.0), 5, 7), torch.full((1, 1, 5, 7), 3.0))


@pytest.mark.parametrize(
    "values, median", [([1.0, 2.0, 2.0, 5.0], 2.0), ([1.0, 1.0, 3.0, 3.0], 2.0), ([2.0] * 4, 2.0), ([3.0, 1.0, 2.0], 2.0)]
)
def test_median_handles_ties_like_numpy(values, median):
    gt = torch.tensor([values])
    ratio = depth_errors_per_image(torch.ones_like(gt), gt)["scale_ratio"].item()
    assert ratio == pytest.approx(median) == pytest.approx(float(np.median(values)))
