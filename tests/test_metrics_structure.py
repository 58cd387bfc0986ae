"""Flatness and straightness metrics against hand computations and a per-instance SVD reference."""

import numpy as np
import pytest
import torch

from plnet_plugin import metrics
from plnet_plugin.metrics import StructureMetricAccumulator, structure_statistics


def grid_rays(height, width, half_fov=0.6):
    """Rays of a symmetric pinhole grid, (3, H, W) float64."""
    x = torch.linspace(-half_fov, half_fov, width, dtype=torch.float64)
    y = torch.linspace(-half_fov, half_fov, height, dtype=torch.float64)
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    return torch.stack([xx, yy, torch.ones_like(xx)])


def cloud_to_depth_and_rays(points):
    """Depth (H, W) and rays (3, H, W) that back-project exactly to ``points`` (3, H, W)."""
    depth = points[2]
    return depth, points / depth


def test_exact_tilted_plane_has_zero_deviation_and_ratio():
    rays = grid_rays(12, 16)
    normal = torch.tensor([0.2, -0.3, -1.0], dtype=torch.float64)
    depth = 3.0 / -(normal[:, None, None] * rays).sum(0)  # n . (Z p) = 3
    labels = torch.ones(12, 16, dtype=torch.long)
    m = metrics.structure_metrics(depth, depth, rays, labels, kind="plane")
    assert m["num_instances"] == m["num_reliable"] == 1
    assert m["avg_dev"] < 1e-12 and m["max_dev"] < 1e-12 and m["ratio"] < 1e-14


def test_plane_with_known_depth_noise_has_known_deviation_and_ratio():
    """Fronto-parallel plane Z = c, prediction Z = c +- e in a checkerboard: the cloud's covariance is
    block-diagonal, so the TLS normal is the z axis and every pixel deviates by exactly e."""
    height, width, c, e = 8, 10, 2.0, 0.01
    rays = grid_rays(height, width)
    sign = torch.tensor([[(-1.0) ** (i + j) for j in range(width)] for i in range(height)], dtype=torch.float64)
    gt = torch.full((height, width), c, dtype=torch.float64)
    pred = gt + e * sign
    labels = torch.ones(height, width, dtype=torch.long)
    m = metrics.structure_metrics(pred, gt, rays, labels, kind="plane")
    x, y = rays[0], rays[1]
    var_x = (x**2).mean() * (c**2 + e**2)
    var_y = (y**2).mean() * (c**2 + e**2)
    assert m["avg_dev"] == pytest.approx(e, rel=1e-9)
    assert m["max_dev"] == pytest.approx(e, rel=1e-9)
    assert m["ratio"] == pytest.approx(float(e**2 / (var_x + var_y + e**2)), rel=1e-9)
    assert m["gt_avg_dev"] < 1e-12


def test_bent_plane_max_deviation_and_reliability_threshold():
    """A roof Z = c + k |x| (symmetric in x): the TLS plane is Z = c + k mean|x|, so the max deviation
    is k * max(max|x| - mean|x|, mean|x| - min|x|); reliability flips at 0.3 m."""
    height, width, c = 6, 20, 3.0
    x = torch.linspace(-1.0, 1.0, width, dtype=torch.float64).expand(height, width)
    y = torch.linspace(-0.5, 0.5, height, dtype=torch.float64)[:, None].expand(height, width)
    absx = x.abs()
    expected_per_k = max(float(absx.max() - absx.mean()), float(absx.mean() - absx.min()))
    for k, reliable in ((0.29 / expected_per_k, 1), (0.31 / expected_per_k, 0)):
        points = torch.stack([x, y, c + k * absx])
        depth, rays = cloud_to_depth_and_rays(points)
        labels = torch.ones(height, width, dtype=torch.long)
        m = metrics.structure_metrics(depth, depth, rays, labels, kind="plane", median_scaling=False)
        assert m["num_instances"] == 1 and m["num_reliable"] == reliable
        if reliable:
            assert m["max_dev"] == pytest.approx(0.29, rel=1e-9)
            assert m["gt_max_dev"] == pytest.approx(0.29, rel=1e-9)


def test_line_with_known_offsets_has_known_deviation_and_ratio():
    """Points at parameters t (each twice) along a 3-D line, offset by +-e perpendicular to it."""
    e = 0.02
    t = torch.linspace(-0.8, 0.8, 10, dtype=torch.float64).repeat_interleave(2)
    s = torch.tensor([1.0, -1.0], dtype=torch.float64).repeat(10)
    direction = torch.tensor([1.0, 0.5, 0.2], dtype=torch.float64)
    direction = direction / direction.norm()
    offset_dir = torch.linalg.cross(direction, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
    offset_dir = offset_dir / offset_dir.norm()
    origin = torch.tensor([0.1, -0.2, 2.5], dtype=torch.float64)
    exact = origin + t[:, None] * direction
    noisy = exact + e * s[:, None] * offset_dir
    # one image row of 20 pixels labelled 7; rays and depth reproduce the noisy cloud exactly
    rays_noisy = (noisy / noisy[:, 2:]).T.reshape(3, 1, 20)
    depth_noisy = noisy[:, 2].reshape(1, 20)
    labels = torch.full((1, 20), 7, dtype=torch.long)
    m = metrics.structure_metrics(depth_noisy, depth_noisy, rays_noisy, labels, kind="line")
    var_t = (t**2).mean()
    assert m["gt_avg_dev"] == pytest.approx(e, rel=1e-9)
    assert m["gt_max_dev"] == pytest.approx(e, rel=1e-9)
    assert m["gt_ratio"] == pytest.approx(float(e**2 / (var_t + e**2)), rel=1e-9)
    assert m["avg_dev"] == pytest.approx(e, rel=1e-9)
    rays = (exact / exact[:, 2:]).T.reshape(3, 1, 20)
    depth = exact[:, 2].reshape(1, 20)
    straight = metrics.structure_metrics(depth, depth, rays, labels, kind="line")
    assert straight["avg_dev"] < 1e-12 and straight["ratio"] < 1e-14


def svd_reference(pred, gt, rays, labels, kind, threshold=0.3):
    """Straightforward per-instance implementation with numpy SVD (loops are fine here)."""
    valid = gt > 0
    scale = np.median(gt[valid]) / np.median(pred[valid])
    devs, maxes, ratios, gt_all = [], [], [], 0
    for label in np.unique(labels[(labels > 0) & valid]):
        sel = (labels == label) & valid
        if sel.sum() < (3 if kind == "plane" else 2):
            continue
        gt_all += 1
        fits = []
        for depth in (gt, pred * scale):
            pts = (rays * depth)[:, sel].T
            centred = pts - pts.mean(0)
            _, sv, vt = np.linalg.svd(centred, full_matrices=False)
            lam = np.concatenate([sv, np.zeros(3 - len(sv))]) ** 2
            if kind == "plane":
                dev = np.abs(centred @ vt[-1]) if len(sv) == 3 else np.zeros(len(pts))
                ratio = lam[2] / lam.sum()
            else:
                dev = np.linalg.norm(np.cross(centred, vt[0]), axis=1)
                ratio = (lam[1] + lam[2]) / lam.sum()
            fits.append((dev, ratio))
        (gt_dev, _), (dev, ratio) = fits
        if gt_dev.max() < threshold:
            devs.append(dev)
            maxes.append(dev.max())
            ratios.append(ratio)
    return {
        "avg_dev": np.concatenate(devs).mean(),
        "max_dev": np.mean(maxes),
        "ratio": np.mean(ratios),
        "num_reliable": len(devs),
        "num_instances": gt_all,
    }


@pytest.mark.parametrize("kind", ["plane", "line"])
def test_matches_per_instance_svd_reference_on_random_scene(kind):
    rng = np.random.default_rng(3)
    height, width = 24, 32
    rays = grid_rays(height, width).numpy()
    gt = 2.0 + rng.uniform(0, 1, (height, width)) * 0.3 + np.linspace(0, 1, width)[None]
    gt[rng.uniform(size=(height, width)) < 0.05] = 0.0  # invalid pixels
    pred = 0.7 * gt * (1 + 0.05 * rng.standard_normal((height, width))) + 0.01
    if kind == "plane":  # 4 x 6 blocks
        labels = np.arange(width)[None] // 4 + 8 * (np.arange(height)[:, None] // 6) + 1
    else:  # runs of 8 pixels along the rows
        labels = np.arange(width)[None] // 8 + 4 * np.arange(height)[:, None] + 1
    labels = labels.astype(np.int64)
    labels[rng.uniform(size=(height, width)) < 0.1] = 0
    labels[0, 0] = 99  # a single-pixel instance: ignored
    expected = svd_reference(pred, gt, rays, labels, kind, threshold=0.15)
    m = metrics.structure_metrics(pred, gt, rays, labels, kind=kind, max_gt_deviation=0.15)
    assert 0 < expected["num_reliable"] < expected["num_instances"]  # the threshold selects a subset
    assert m["num_instances"] == expected["num_instances"]
    assert m["num_reliable"] == expected["num_reliable"]
    for name in ("avg_dev", "max_dev", "ratio"):
        assert m[name] == pytest.approx(expected[name], rel=1e-7)


def test_median_scaling_makes_deviation_scale_invariant():
    rays = grid_rays(10, 10)
    gt = 2.0 + 0.05 * torch.rand(10, 10, dtype=torch.float64)
    labels = torch.ones(10, 10, dtype=torch.long)
    ref = metrics.structure_metrics(gt, gt, rays, labels)
    scaled = metrics.structure_metrics(3 * gt, gt, rays, labels)
    unscaled = metrics.structure_metrics(3 * gt, gt, rays, labels, median_scaling=False)
    assert scaled["avg_dev"] == pytest.approx(ref["gt_avg_dev"], rel=1e-9)
    assert unscaled["avg_dev"] == pytest.approx(3 * ref["gt_avg_dev"], rel=1e-9)
    assert unscaled["ratio"] == pytest.approx(ref["gt_ratio"], rel=1e-9)


def test_invalid_gt_pixels_and_the_instance_mask_are_excluded():
    rays = grid_rays(8, 8)
    gt = torch.full((8, 8), 2.0, dtype=torch.float64)
    pred = gt.clone()
    pred[3, 3] = 50.0
    labels = torch.ones(8, 8, dtype=torch.long)
    gt_hole = gt.clone()
    gt_hole[3, 3] = 0.0
    assert metrics.structure_metrics(pred, gt_hole, rays, labels)["avg_dev"] < 1e-12
    mask = torch.ones(8, 8, dtype=torch.bool)
    mask[3, 3] = False
    assert metrics.structure_metrics(pred, gt, rays, labels, instance_mask=mask)["avg_dev"] < 1e-12
    assert metrics.structure_metrics(pred, gt, rays, labels, mask=mask)["avg_dev"] > 0.1   # mask: median only
    assert metrics.structure_metrics(pred, gt, rays, labels)["avg_dev"] > 0.1


def _tls_plane_deviations(points: np.ndarray) -> np.ndarray:
    """|(X - mean) . e3| of an (N, 3) point set, by an SVD of the centred points (not eigh)."""
    centred = points - points.mean(0)
    return np.abs(centred @ np.linalg.svd(centred, full_matrices=False)[2][2])


def crop_case():
    """One tilted GT plane over a 12x16 image; a centre 'crop' (rows 2:10, cols 3:13) where the
    prediction is the GT halved, and a 0.3 m bump outside the crop, on the instance's border."""
    rays = grid_rays(12, 16)
    normal = torch.tensor([0.1, -0.2, -1.0], dtype=torch.float64)
    gt = 3.0 / -(normal[:, None, None] * rays).sum(0)
    crop = torch.zeros(12, 16, dtype=torch.bool)
    crop[2:10, 3:13] = True
    pred = gt / 2
    pred[:, :3] += 0.15   # outside the crop: 0.3 m after the x2 median scaling
    return pred, gt, rays, torch.ones(12, 16, dtype=torch.long), crop


def test_official_protocol_uses_the_crop_for_the_median_and_scores_the_whole_instance():
    pred, gt, rays, labels, crop = crop_case()
    stats = structure_statistics(pred, gt, rays, labels, "plane", mask=crop, max_gt_deviation=1.0)
    assert stats["scale_ratio"].item() == pytest.approx(2.0, rel=1e-12)   # median inside the crop only
    assert stats["num_points"].item() == 12 * 16                            # every pixel of the instance
    points = (2.0 * pred * rays).reshape(3, -1).T.numpy()
    expected = _tls_plane_deviations(points)
    assert stats["dev_sum"].item() / stats["num_points"].item() == pytest.approx(expected.mean(), rel=1e-9)
    assert stats["max_dev_sum"].item() == pytest.approx(expected.max(), rel=1e-9) and expected.mean() > 0.01


def test_clipped_instances_keep_only_the_pixels_inside_the_crop():
    pred, gt, rays, labels, crop = crop_case()
    stats = structure_statistics(pred, gt, rays, labels, "plane", mask=crop, instance_mask=crop, max_gt_deviation=1.0)
    assert stats["scale_ratio"].item() == pytest.approx(2.0, rel=1e-12)
    assert stats["num_points"].item() == 8 * 10
    assert stats["dev_sum"].item() < 1e-9   # inside the crop the scaled prediction is the GT plane


def test_median_ratio_uses_the_depth_metrics_valid_range():
    """Ground truth beyond max_depth (or below min_depth) does not enter the median, in either metric."""
    rays = grid_rays(4, 4)
    gt = torch.full((4, 4), 2.0, dtype=torch.float64)
    gt[:2] = 12.0   # eight far pixels: beyond the 10 m range
    gt[2, :2] = 0.005   # two near pixels: below 0.01 m; six pixels at 2 m remain
    pred = torch.ones(4, 4, dtype=torch.float64)
    labels = torch.ones(4, 4, dtype=torch.long)
    stats = structure_statistics(pred, gt, rays, labels)
    depth = metrics.depth_errors_per_image(pred, gt)
    assert stats["scale_ratio"].item() == 2.0 == depth["scale_ratio"].item()
    assert structure_statistics(pred, gt, rays, labels, max_depth=20.0)["scale_ratio"].item() == 12.0   # 6 x 2, 8 x 12
    everything = structure_statistics(pred, gt, rays, labels, min_depth=0.001, max_depth=20.0)["scale_ratio"].item()
    assert everything == 7.0   # all 16 pixels: the middle two are 2 and 12
    assert structure_statistics(pred, gt, rays, labels, mask=gt < 5)["scale_ratio"].item() == 2.0


def test_accumulator_pools_pixels_and_averages_instances_over_images():
    """Image 0: one 8x8 plane, every pixel 0.01 off; image 1: a 2x4 plane, every pixel 0.04 off."""
    rays = grid_rays(8, 8)
    sign = torch.tensor([[(-1.0) ** (i + j) for j in range(8)] for i in range(8)], dtype=torch.float64)
    gt = torch.full((2, 8, 8), 2.0, dtype=torch.float64)
    pred = gt + torch.stack([0.01 * sign, 0.04 * sign])
    labels = torch.zeros(2, 8, 8, dtype=torch.long)
    labels[0] = 1
    labels[1, 3:5, 2:6] = 5
    acc = StructureMetricAccumulator("plane")
    rows = acc.update(pred[:1], gt[:1], rays, labels[:1]) + acc.update(pred[1:], gt[1:], rays, labels[1:])
    m = acc.compute()
    pooled = (64 * 0.01 + 8 * 0.04) / 72
    # the 2x4 patch is centred on the optical axis, so its checkerboard is balanced: each pixel deviates 0.04
    assert rows[0]["avg_dev"] == pytest.approx(0.01, rel=1e-6)
    assert rows[1]["avg_dev"] == pytest.approx(0.04, rel=1e-6)
    assert m["avg_dev"] == pytest.approx(pooled, rel=1e-6)
    assert m["max_dev"] == pytest.approx((0.01 + 0.04) / 2, rel=1e-6)
    assert m["num_images"] == 2 and m["num_reliable"] == 2
    batched = metrics.structure_metrics(pred, gt, rays[None].expand(2, -1, -1, -1), labels)
    assert batched["avg_dev"] == pytest.approx(m["avg_dev"], rel=1e-12)


def test_deviation_maps_cover_reliable_instances_only():
    rays = grid_rays(8, 8)
    gt = torch.full((8, 8), 2.0, dtype=torch.float64)
    sign = torch.tensor([[(-1.0) ** (i + j) for j in range(4)] for i in range(8)], dtype=torch.float64)
    gt[:, 4:] = 2.0 + 0.5 * sign  # a +-0.5 m checkerboard: max deviation about 0.5 m, unreliable
    labels = torch.ones(8, 8, dtype=torch.long)
    labels[:, 4:] = 2
    stats = structure_statistics(gt, gt, rays, labels, return_maps=True)
    assert stats["reliable"][0, :, :4].all() and not stats["reliable"][0, :, 4:].any()
    assert torch.isnan(stats["deviation"][0, :, 4:]).all()
    assert (stats["deviation"][0, :, :4] < 1e-12).all()


def test_empty_labels_give_nan_metrics_and_zero_counts():
    rays = grid_rays(4, 4)
    depth = torch.ones(4, 4)
    m = metrics.structure_metrics(depth, depth, rays, torch.zeros(4, 4, dtype=torch.long))
    assert m["num_instances"] == 0 and np.isnan(m["avg_dev"])


def test_bad_input_raises_value_error():
    rays = grid_rays(4, 4)
    depth = torch.ones(4, 4)
    labels = torch.ones(4, 4, dtype=torch.long)
    with pytest.raises(ValueError, match="kind"):
        metrics.structure_metrics(depth, depth, rays, labels, kind="circle")
    with pytest.raises(ValueError, match="labels"):
        metrics.structure_metrics(depth, depth, rays, labels.float())
    with pytest.raises(ValueError, match="rays"):
        metrics.structure_metrics(depth, depth, rays[:, :3], labels)
    with pytest.raises(ValueError, match="gt_depth"):
        metrics.structure_metrics(depth, torch.ones(3, 4), rays, labels)
