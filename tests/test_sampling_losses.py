"""Keyset sampling and the L_pc / L_lc / L_cos / L_ds / L_ssp losses against known answers."""

import pytest
import torch

import plnet_plugin as pp
from plnet_plugin.losses.line import triangle_area2
from plnet_plugin.losses.plane import tetrahedron_volume6

K = torch.tensor([[[40.0, 0.0, 15.5], [0.0, 40.0, 11.5], [0.0, 0.0, 1.0]]])


def blocks(batch=2, height=24, width=32):
    """Labels: four rectangles of different areas, a zero band and, in image 1, nothing."""
    labels = torch.zeros(batch, height, width, dtype=torch.long)
    labels[0, :12, :16] = 1  # 192 px
    labels[0, :12, 16:] = 2  # 192 px
    labels[0, 12:20, :8] = 3  # 64 px
    labels[0, 20:, :] = 4  # 128 px
    return labels


def test_sets_stay_inside_one_instance_and_follow_area():
    labels = blocks()
    idx, valid = pp.sample_point_sets(labels, 576, 4, generator=torch.Generator().manual_seed(1))
    assert idx.shape == (2, 576, 4) and valid.tolist() == [True, False]
    owner = labels.flatten(1)[0][idx[0]]
    assert torch.all(owner == owner[:, :1]) and torch.all(owner > 0)
    counts = torch.bincount(owner[:, 0], minlength=5)[1:]
    # areas 192:192:64:128 of 576 labelled pixels -> exactly 192, 192, 64, 128 sets
    assert counts.tolist() == [192, 192, 64, 128]


def test_every_instance_gets_a_set_when_possible():
    labels = torch.zeros(1, 40, 40, dtype=torch.long)
    labels[0, :, :30] = 1
    labels[0, 0, 39] = 2  # one pixel
    labels[0, 5:7, 35:37] = 3  # four pixels
    idx, _ = pp.sample_point_sets(labels, 16, 3)
    owners = set(labels.flatten()[idx[0, :, 0]].tolist())
    assert owners == {1, 2, 3}


def test_allocation_sums_and_proportions():
    counts = torch.tensor([[500, 300, 200, 0], [0, 0, 0, 0], [1, 0, 0, 999]])
    quotas = pp.allocate_sets(counts, 100)
    assert quotas.sum(1).tolist() == [100, 0, 100]
    assert quotas[0].tolist() == [50, 30, 20, 0]
    assert quotas[2, 0] >= 1 and quotas[2, 3] >= 98


def test_same_seed_same_sets_and_index_path_agrees():
    labels = blocks()
    a = pp.sample_point_sets(labels, 64, 4, generator=torch.Generator().manual_seed(5))
    b = pp.sample_point_sets(labels, 64, 4, generator=torch.Generator().manual_seed(5))
    c = pp.sample_point_sets(labels, 64, 4, generator=torch.Generator().manual_seed(6))
    index = pp.instance_index(labels, max_ids=16)
    d = pp.sample_point_sets(labels, 64, 4, generator=torch.Generator().manual_seed(5), index=index)
    assert torch.equal(a[0], b[0]) and not torch.equal(a[0], c[0])
    assert torch.equal(a[0][0], d[0][0])  # same order, same counts -> same pixels


def test_instance_index_collates_per_image():
    labels = blocks()
    orders, counts = zip(*(pp.instance_index(labels[i], max_ids=8) for i in range(2)))
    batched = pp.instance_index(labels, max_ids=8)
    assert torch.equal(torch.stack(orders), batched[0]) and torch.equal(torch.stack(counts), batched[1])
    with pytest.raises(ValueError, match="max_ids"):
        pp.instance_index(labels, max_ids=4)


def test_known_tetrahedron_and_triangle():
    # unit right-angle tetrahedron: volume 1/6 -> |det| = 1; scaled by (2, 3, 4): volume 4
    tet = torch.tensor([[2.0, 0, 0], [0, 3.0, 0], [0, 0, 4.0], [0, 0, 0]])
    assert tetrahedron_volume6(tet).item() == pytest.approx(6 * 4.0)
    coplanar = torch.tensor([[1.0, 2, 5], [3, -1, 5], [0.5, 0.5, 5], [7, 7, 5]])
    assert tetrahedron_volume6(coplanar).item() == pytest.approx(0.0, abs=1e-6)
    tri = torch.tensor([[0.0, 0, 1], [3.0, 0, 1], [0, 4.0, 1]])  # legs 3, 4: area 6
    assert triangle_area2(tri).item() == pytest.approx(12.0)
    collinear = torch.tensor([[1.0, 1, 1], [2, 3, 4], [3, 5, 7]])
    assert triangle_area2(collinear).item() == pytest.approx(0.0, abs=1e-6)


def plane_points(height=24, width=32):
    rays = pp.pixel_rays(K, height, width)
    depth = 1.0 / (0.3 + 0.1 * rays[:, :1] - 0.2 * rays[:, 1:2])
    return pp.backproject(depth, rays), rays, depth


def test_plane_consistency_zero_on_plane_positive_off_plane():
    points, rays, depth = plane_points()
    labels = blocks(1)
    assert pp.plane_consistency(points, labels).item() < 1e-5
    bumpy = pp.backproject(depth * (1 + 0.2 * torch.rand_like(depth)), rays)
    assert pp.plane_consistency(bumpy, labels).item() > 1e-3


def test_plane_consistency_matches_hand_mean_of_volumes():
    points, rays, depth = plane_points()
    points = points + 0.05 * torch.randn_like(points)
    labels = blocks(1)
    gen = torch.Generator().manual_seed(3)
    idx, valid = pp.sample_point_sets(labels, 32, 4, generator=gen)
    loss = pp.PlaneConsistency(num_sets=32, normalize=False)(points, keysets=(idx, valid))
    flat = points.flatten(2)[0].T  # (N, 3)
    a, b, c, d = (flat[idx[0, :, i]] for i in range(4))
    expected = torch.linalg.det(torch.stack([a - d, b - d, c - d], dim=1)).abs().mean()
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)


def test_normalize_divides_by_mean_depth():
    points, _, _ = plane_points()
    points = points + 0.05 * torch.randn_like(points)
    labels = blocks(1)
    keys = pp.sample_point_sets(labels, 32, 4, generator=torch.Generator().manual_seed(0))
    plain = pp.plane_consistency(points, num_sets=32, normalize=False, keysets=keys)
    normed = pp.plane_consistency(points, num_sets=32, normalize=True, keysets=keys)
    mean_depth = points[:, 2].mean()
    assert normed.item() == pytest.approx(plain.item() / mean_depth.item() ** 3, rel=1e-4)
    scaled = pp.plane_consistency(points * 7.0, num_sets=32, normalize=True, keysets=keys)
    assert scaled.item() == pytest.approx(normed.item(), rel=1e-4)  # scale invariant


def test_line_consistency_zero_on_3d_line_positive_on_curve():
    points, rays, depth = plane_points()
    labels = torch.zeros(1, 24, 32, dtype=torch.long)
    labels[0, 10, 2:30] = 1  # an image row on a plane: a 3-D line
    labels[0, 3:20, 7] = 2  # an image column
    assert pp.line_consistency(points, labels).item() < 1e-5
    wavy = pp.backproject(depth * (1 + 0.3 * torch.sin(rays[:, :1] * 20)), rays)
    assert pp.LineConsistency()(wavy, labels).item() > 1e-3


def test_losses_give_gradients_and_graph_keeping_zero():
    points = torch.randn(2, 3, 8, 8).abs().requires_grad_()
    labels = torch.ones(2, 8, 8, dtype=torch.long)
    (pp.plane_consistency(points, labels) + pp.line_consistency(points, labels)).backward()
    assert points.grad is not None and points.grad.abs().sum() > 0
    empty = torch.zeros(2, 8, 8, dtype=torch.long)
    zero = pp.plane_consistency(points, empty) + pp.line_consistency(points, empty)
    assert zero.item() == 0.0 and zero.requires_grad
    zero.backward()
    assert torch.isfinite(points.grad).all()


def test_collinear_sets_have_finite_gradients():
    points, _, _ = plane_points(8, 8)
    points = points.clone().requires_grad_()
    labels = torch.zeros(1, 8, 8, dtype=torch.long)
    labels[0, 4] = 1
    pp.line_consistency(points, labels).backward()
    assert torch.isfinite(points.grad).all()


@pytest.mark.parametrize("fn", [pp.plane_consistency, pp.line_consistency])
def test_bad_inputs_name_the_argument(fn):
    points = torch.rand(1, 3, 8, 8)
    labels = torch.ones(1, 8, 8, dtype=torch.long)
    with pytest.raises(ValueError, match="points"):
        fn(torch.rand(3, 8, 8), labels)
    with pytest.raises(ValueError, match="labels"):
        fn(points, labels.float())
    with pytest.raises(ValueError, match="labels"):
        fn(points, torch.ones(1, 8, 7, dtype=torch.long))
    with pytest.raises(ValueError, match="points"):
        fn(torch.full((1, 3, 8, 8), float("nan")), labels)
    with pytest.raises(ValueError, match="labels"):
        pp.sample_point_sets(torch.ones(8, 8, dtype=torch.long), 4, 4)


def test_planar_smoothness_zero_for_constant_and_edge_aware():
    image = torch.rand(1, 3, 16, 16)
    const = torch.tensor([0.1, -0.3, 0.6]).view(1, 3, 1, 1).expand(1, 3, 16, 16)
    assert pp.planar_smoothness(const, image).item() == 0.0
    coeff = torch.zeros(1, 3, 16, 16)
    coeff[..., :8] = 1.0
    coeff[..., 8:] = 2.0  # a step at column 8
    flat_img = torch.zeros(1, 3, 16, 16)
    edge_img = flat_img.clone()
    edge_img[..., 8:] = 1.0  # an image edge at the same place down-weights the step
    assert pp.planar_smoothness(coeff, edge_img) < pp.planar_smoothness(coeff, flat_img)
    # hand value on the flat image: per-channel |mean| = 1.5, step 1/1.5 in 16 of 16*15 x-gradients
    assert pp.planar_smoothness(coeff, flat_img).item() == pytest.approx((1 / 1.5) / 15, rel=1e-5)


def test_planar_smoothness_scale_invariant_and_disparity_form():
    image = torch.rand(2, 3, 10, 12)
    coeff = torch.randn(2, 3, 10, 12)
    assert pp.PlanarSmoothness()(coeff * 5, image).item() == pytest.approx(
        pp.planar_smoothness(coeff, image).item(), rel=1e-4
    )
    disp = torch.rand(2, 1, 10, 12) + 0.1
    assert pp.DisparitySmoothness()(disp, image).item() == pytest.approx(
        pp.planar_smoothness(disp.expand(-1, 3, -1, -1), image).item(), rel=1e-5
    )
    with pytest.raises(ValueError, match="coeff"):
        pp.planar_smoothness(disp, image)


def test_superpixel_plane_loss_fits_planes_and_sees_bumps():
    rays = pp.pixel_rays(K, 40, 40)
    depth = 1.0 / (0.3 + 0.1 * rays[:, :1] - 0.2 * rays[:, 1:2])
    labels = torch.ones(1, 40, 40, dtype=torch.long)
    assert pp.superpixel_plane_loss(depth, rays, labels, min_area=100).item() < 1e-3
    bumpy = depth.clone()
    bumpy[..., 10:20, 10:20] += 0.5
    loss = pp.SuperpixelPlaneLoss(min_area=100)(bumpy.requires_grad_(), rays, labels)
    assert loss.item() > 0.01
    loss.backward()
    assert torch.isfinite(bumpy.grad).all() and bumpy.grad.abs().sum() > 0
    small = pp.superpixel_plane_loss(bumpy, rays, labels, min_area=10_000)  # no region large enough
    assert small.item() == 0.0 and small.requires_grad
