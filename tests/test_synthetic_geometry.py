"""Geometric ground truth of the synthetic generator: depth, poses, intrinsics, planes, lines agree."""

from __future__ import annotations

import math

import numpy as np

import pytest
import torch

from plnet_plugin.data import SyntheticScene
from plnet_plugin.data.synthetic import SceneConfig, nyu_intrinsics, visible_segments
from plnet_plugin.data.synthetic.primitives import (
    intersect_boxes,
    intersect_cylinders,
    intersect_room_interior,
    intersect_spheres,
)


@pytest.fixture(scope="module")
def scene() -> SyntheticScene:
    return SyntheticScene(seed=1, height=120, width=160, num_frames=60)


def backproject(depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """(H, W, 3) float64 camera points X = depth * ((u - cx)/fx, (v - cy)/fy, 1)."""
    H, W = depth.shape
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
    rays = torch.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], torch.ones_like(u)], -1)
    return depth.to(torch.float64)[..., None] * rays


def test_render_contract(scene):
    f = scene.render(7)
    assert f["rgb"].shape == (120, 160, 3) and f["rgb"].dtype == torch.uint8
    assert f["depth"].shape == (120, 160) and f["depth"].dtype == torch.float32
    assert f["planes"].shape == (120, 160) and f["planes"].dtype == torch.int64
    assert torch.isfinite(f["depth"]).all() and (f["depth"] > 0.3).all()
    torch.testing.assert_close(f["K"], nyu_intrinsics(120, 160))
    assert f["K"][0, 0].item() == pytest.approx(518.8579 * 160 / 640)
    R = f["pose"][:3, :3]
    torch.testing.assert_close(R @ R.T, torch.eye(3, dtype=torch.float64))
    assert torch.det(R).item() == pytest.approx(1.0)
    assert isinstance(f["lines"], list) and all(set(s) == {"p3d", "p2d"} for s in f["lines"])


def test_bad_arguments_raise(scene):
    with pytest.raises(ValueError, match="index"):
        scene.render(60)
    with pytest.raises(ValueError, match="height"):
        SyntheticScene(seed=0, height=0, width=8, num_frames=2)
    with pytest.raises(ValueError, match="noise_std"):
        SyntheticScene(seed=0, height=8, width=8, num_frames=2, noise_std=-1.0)
    with pytest.raises(ValueError, match="supersample"):
        SyntheticScene(seed=0, height=8, width=8, num_frames=2, supersample=2)


def _warp_error(scene: SyntheticScene, src: int, dst: int, pose_of_dst: torch.Tensor) -> tuple[float, float]:
    """Mean |I_src - I_dst(warp)| in [0, 1] over co-visible pixels, and the co-visible share."""
    a, b = scene.render(src), scene.render(dst)
    K = a["K"]
    X = backproject(a["depth"], K).reshape(-1, 3)
    world = X @ a["pose"][:3, :3].T + a["pose"][:3, 3]
    w2c = torch.linalg.inv(pose_of_dst)
    Y = world @ w2c[:3, :3].T + w2c[:3, 3]
    u = K[0, 0] * Y[:, 0] / Y[:, 2] + K[0, 2]
    v = K[1, 1] * Y[:, 1] / Y[:, 2] + K[1, 2]
    H, W = a["depth"].shape
    inside = (Y[:, 2] > 0.1) & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    ui, vi = u.round().long().clamp(0, W - 1), v.round().long().clamp(0, H - 1)
    # co-visible: the destination frame sees this point (not occluded) and no depth edge is near
    depth_b = b["depth"].to(torch.float64)
    edge = torch.nn.functional.max_pool2d(depth_b[None, None], 3, 1, 1)[0, 0] - (
        -torch.nn.functional.max_pool2d(-depth_b[None, None], 3, 1, 1)[0, 0])
    agree = (depth_b[vi, ui] - Y[:, 2]).abs() < 0.01 * Y[:, 2]
    mask = inside & agree & (edge[vi, ui] < 0.02 * Y[:, 2])
    grid = torch.stack([u / (W - 1) * 2 - 1, v / (H - 1) * 2 - 1], -1).reshape(1, H, W, 2).float()
    img_b = b["rgb"].permute(2, 0, 1)[None].float() / 255
    warped = torch.nn.functional.grid_sample(img_b, grid, align_corners=True)[0].permute(1, 2, 0).reshape(-1, 3)
    img_a = a["rgb"].reshape(-1, 3).float() / 255
    err = (warped - img_a).abs().mean(1)[mask]
    return err.mean().item(), mask.double().mean().item()


def test_photometric_reprojection_t_to_t_plus_5(scene):
    """Depth, pose and intrinsics agree: warping frame t+5 into frame t reproduces frame t's colours."""
    err, covisible = _warp_error(scene, 20, 25, scene.render(25)["pose"])
    assert covisible > 0.5
    assert err < 0.012
    # the check can fail: a wrong pose (that of frame t+15) leaves a much larger error
    wrong, _ = _warp_error(scene, 20, 25, scene.render(35)["pose"])
    assert wrong > 3 * err


def _photometric_error_at_truth(scene: SyntheticScene, target: int, source: int) -> float:
    """The training loss's per-pixel error (SSIM + L1), mean over the image, of ``source`` warped
    into ``target`` with the true depth and motion."""
    from plnet_plugin.baseline.photometric import photometric_error
    from plnet_plugin.baseline.view_synthesis import relative_motion, warp_source

    a, b = scene.render(target), scene.render(source)
    image = lambda frame: frame["rgb"].permute(2, 0, 1)[None].float() / 255  # noqa: E731
    motion = relative_motion(torch.stack([a["pose"], b["pose"]])[None].float())[:, 0]
    warped, _ = warp_source(image(b), a["depth"][None, None], motion, a["K"].float()[None])
    return photometric_error(warped, image(a)).mean().item()


@pytest.mark.parametrize("seed", [0, 1])
def test_supersampling_keeps_geometry_and_removes_texture_aliasing(seed):
    """3 x 3 rays per pixel: depth, plane ids, K and lines are the centre ray's (those of one ray
    per pixel), while the photometric error at the true depth and pose, which aliased textures
    raise, drops below 60 % of the one-ray value (measured 0.43 and 0.42 for these seeds)."""
    point, box = (SyntheticScene(seed, 60, 80, num_frames=30, supersample=s) for s in (1, 3))
    a, b = point.render(20), box.render(20)
    assert torch.equal(a["depth"], b["depth"]) and torch.equal(a["planes"], b["planes"])
    assert torch.equal(a["K"], b["K"]) and a["lines"] == b["lines"]
    assert (a["rgb"].float() - b["rgb"].float()).abs().mean() < 5  # same picture, antialiased
    assert _photometric_error_at_truth(box, 20, 25) < 0.6 * _photometric_error_at_truth(point, 20, 25)


@pytest.mark.parametrize("seed", [0, 2])
def test_plane_instances_are_coplanar_within_depth_quantisation(seed):
    s = SyntheticScene(seed=seed, height=60, width=80, num_frames=40)
    tables = s.surfaces
    planar = torch.nonzero(tables.planar)[:, 0]
    n_ids = int(tables.plane_id.max()) + 1
    normal_of = torch.zeros(n_ids, 3, dtype=torch.float64)
    offset_of = torch.zeros(n_ids, dtype=torch.float64)
    normal_of[tables.plane_id[planar]] = tables.normal[planar].double()
    offset_of[tables.plane_id[planar]] = tables.offset[planar]
    for index in (0, 39):
        f = s.render(index)
        depth_mm = torch.round(f["depth"].double() * 1000)
        assert depth_mm.max() < 65535
        X = backproject(depth_mm / 1000, f["K"]).reshape(-1, 3)
        ids = f["planes"].reshape(-1)
        labelled = ids > 0
        R, t = f["pose"][:3, :3], f["pose"][:3, 3]
        n_cam = normal_of[ids] @ R  # world normal in camera coordinates (R^T n per row)
        d_cam = offset_of[ids] - (normal_of[ids] * t).sum(1)
        residual = ((n_cam * X).sum(1) - d_cam)[labelled]
        # a depth rounded by <= 0.5 mm moves X along its ray p by <= 0.5 mm * |p|
        p_norm = (X / (depth_mm.reshape(-1, 1) / 1000)).norm(dim=1)[labelled]
        assert (residual.abs() <= 0.5e-3 * p_norm + 1e-6).all()
        # and a total-least-squares fit of each large instance is flat to < 1 mm
        for pid in ids[labelled].unique():
            pts = X[ids == pid]
            if len(pts) < 30:
                continue
            centred = pts - pts.mean(0)
            smallest = torch.linalg.eigvalsh(centred.T @ centred / len(pts))[0]
            assert smallest.clamp_min(0).sqrt() < 1e-3


def _scene_with_curved_pixels() -> tuple[SyntheticScene, dict]:
    for seed in range(40):
        s = SyntheticScene(seed=seed, height=60, width=80, num_frames=200)
        if len(s.layout.sph_center) == 0 or len(s.layout.cyl_base) == 0:
            continue
        for index in range(0, 200, 20):
            f = s.render(index)
            if (f["planes"] == 0).sum() > 20:
                return s, f
    raise AssertionError("no scene among seeds 0..39 shows a curved object")


def test_curved_objects_are_label_zero():
    s, f = _scene_with_curved_pixels()
    L = s.layout
    X = backproject(f["depth"], f["K"]).reshape(-1, 3)
    world = X @ f["pose"][:3, :3].T + f["pose"][:3, 3]
    on_sphere = ((world[:, None] - torch.from_numpy(L.sph_center)[None]).norm(dim=2)
                 - torch.from_numpy(L.sph_radius)[None]).abs().amin(1) < 1e-3
    rel = world[:, None] - torch.from_numpy(L.cyl_base)[None]
    radial = rel[..., :2].norm(dim=2) - torch.from_numpy(L.cyl_radius)[None]
    below_cap = (rel[..., 2] >= -1e-4) & (rel[..., 2] < torch.from_numpy(L.cyl_height)[None] - 1e-3)
    on_side = ((radial.abs() < 1e-3) & below_cap).any(1)
    curved = on_sphere | on_side
    zero = f["planes"].reshape(-1) == 0
    assert curved.sum() > 20
    assert torch.equal(zero, curved)


def test_line_segments_project_and_lie_on_visible_scene_edges(scene):
    K = scene.K
    world_segs = scene.segments
    count = 0
    for index in (0, 30, 59):
        f = scene.render(index)
        pose = f["pose"]
        far = torch.nn.functional.max_pool2d(f["depth"][None, None].double(), 3, 1, 1)[0, 0]
        for seg in f["lines"]:
            p3d, p2d = torch.tensor(seg["p3d"], dtype=torch.float64), torch.tensor(seg["p2d"], dtype=torch.float64)
            proj = p3d @ K.T
            torch.testing.assert_close(proj[:, :2] / proj[:, 2:], p2d, atol=1e-6, rtol=0)
            assert (p3d[:, 2] > 0).all()
            assert (p2d >= -1e-6).all() and (p2d[:, 0] <= 159 + 1e-6).all() and (p2d[:, 1] <= 119 + 1e-6).all()
            # both endpoints lie on one of the scene's straight edges
            world = p3d @ pose[:3, :3].T + pose[:3, 3]
            a, b = world_segs[:, 0], world_segs[:, 1]
            ab = b - a
            dist = []
            for q in world:
                s = (((q - a) * ab).sum(1) / (ab * ab).sum(1)).clamp(0, 1)
                dist.append((a + s[:, None] * ab - q).norm(dim=1))
            assert (torch.stack(dist).amax(0).min() < 1e-6)
            # the midpoint is not hidden behind a nearer surface
            mid = p3d.mean(0)
            u, v = (K @ mid)[:2].div(mid[2]).round().long()
            assert far[v, u] >= mid[2] * 0.97 - 0.01
            count += 1
    assert count > 10


def test_visible_segments_cuts_occluded_part_and_clips_to_image():
    K = torch.tensor([[50.0, 0, 20], [0, 50.0, 15], [0, 0, 1]], dtype=torch.float64)
    pose = torch.eye(4, dtype=torch.float64)
    depth = torch.full((30, 40), 2.0)
    depth[:, 21:] = 0.5  # an occluder in front of the right half
    seg = torch.tensor([[[-0.3, 0.0, 1.0], [0.3, 0.0, 1.0]]], dtype=torch.float64)  # u = 5 .. 35 at v = 15
    (out,) = visible_segments(seg, pose, K, depth)
    (u0, v0), (u1, v1) = out["p2d"]
    assert (u0, v0) == pytest.approx((5.0, 15.0)) and v1 == pytest.approx(15.0)
    assert 19.5 <= u1 <= 21.5  # visible up to the occluder (within the 3 x 3 tolerance and sampling)
    hidden = torch.tensor([[[0.1, 0.0, 1.0], [0.3, 0.0, 1.0]]], dtype=torch.float64)
    assert visible_segments(hidden, pose, K, depth) == []
    wide = torch.tensor([[[-1.0, -0.1, 1.0], [0.0, -0.1, 1.0]]], dtype=torch.float64)  # starts left of the image
    (out,) = visible_segments(wide, pose, K, depth)
    assert out["p2d"][0][0] == pytest.approx(0.0, abs=1e-9) and out["p3d"][0][0] == pytest.approx(-0.4)
    behind = torch.tensor([[[0.0, 0.0, -1.0], [0.0, 0.1, -2.0]]], dtype=torch.float64)
    assert visible_segments(behind, pose, K, depth) == []


def test_primitive_intersections_known_values():
    o = torch.tensor([-5.0, 0.0, 0.5])
    d = torch.tensor([[1.0, 0.0, 0.0], [1.0, 0.0, 0.5]])
    t, idx = intersect_boxes(o, d, torch.tensor([[0.0, 0.0, 0.5]]), torch.tensor([[1.0, 1.0, 0.5]]),
                             torch.tensor([math.pi / 4]))
    assert t[0].item() == pytest.approx(5 - math.sqrt(2), abs=1e-5)
    assert math.isinf(t[1].item())  # rises above the box top (z = 1) before reaching it
    t, idx = intersect_cylinders(o, d[:1], torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0]]), torch.tensor([1.0, 1.0]),
                                 torch.tensor([1.0, 1.0]))
    assert t[0].item() == pytest.approx(4.0) and idx[0].item() == 0
    down = torch.tensor([[0.0, 0.0, -1.0]])
    t, idx = intersect_cylinders(torch.tensor([0.2, 0.0, 3.0]), down, torch.tensor([[0.0, 0.0, 0.0]]),
                                 torch.tensor([1.0]), torch.tensor([1.5]))
    assert t[0].item() == pytest.approx(1.5) and idx[0].item() == 1  # the cap of cylinder 0
    t, idx = intersect_spheres(o, d[:1], torch.tensor([[0.0, 0.0, 0.5], [2.0, 0.0, 0.5]]), torch.tensor([0.5, 0.5]))
    assert t[0].item() == pytest.approx(4.5) and idx[0].item() == 0
    t, face = intersect_room_interior(torch.tensor([1.0, 1.0, 1.0]), torch.tensor([[0.0, -2.0, 0.0], [0.0, 0.0, 1.0]]),
                                      torch.tensor([4.0, 3.0, 2.5]))
    assert t.tolist() == pytest.approx([0.5, 1.5]) and face.tolist() == [2, 5]


def test_depth_is_z_not_ray_length():
    """A fronto-parallel wall has constant depth across the image although its rays differ in length."""
    s = SyntheticScene(seed=4, height=60, width=80, num_frames=2)
    f = s.render(0)
    X = backproject(f["depth"], f["K"]).reshape(-1, 3)
    world = X @ f["pose"][:3, :3].T + f["pose"][:3, 3]
    room = torch.from_numpy(s.layout.room)
    on_boundary = torch.minimum(world.abs(), (world - room).abs()).amin(1) < 1e-3
    # every room pixel back-projects onto the room boundary, which only holds for z depth
    room_pixels = (f["planes"].reshape(-1) >= 1) & (f["planes"].reshape(-1) <= 6)
    assert room_pixels.sum() > 100 and on_boundary[room_pixels].all()


def test_empty_room_renders_only_room_faces():
    config = SceneConfig(furniture=(0, 0), curved=(0, 0), decorations=(0, 0))
    s = SyntheticScene(seed=5, height=30, width=40, num_frames=3, config=config)
    f = s.render(1)
    assert len(s.layout.box_center) == 0 and ((f["planes"] >= 1) & (f["planes"] <= 6)).all()
    # the room's junctions are the only lines, and there are some in view
    assert 0 < len(f["lines"]) <= 12


def test_camera_presets_keep_the_room_and_trade_rotation_for_translation():
    """'walk' moves the same room's camera at walking pace with a steady heading: between frames
    t and t + 5 it translates more than twice as far and turns less than half as much as
    'handheld', whose inward-turning loop makes rotation dominate the flow."""
    from plnet_plugin.baseline.view_synthesis import relative_motion
    from plnet_plugin.data.synthetic import CAMERA_MOTIONS, scene_config

    def motion(camera, seed):
        scene = SyntheticScene(seed, 24, 32, num_frames=300, config=scene_config(camera))
        T = relative_motion(torch.stack([scene.poses[:-5], scene.poses[5:]], 1).float())[:, 0]
        angle = torch.rad2deg(torch.arccos(((T[:, :3, :3].diagonal(dim1=1, dim2=2).sum(1) - 1) / 2).clamp(-1, 1)))
        return scene.layout, T[:, :3, 3].norm(dim=1).median(), angle.median()

    assert set(CAMERA_MOTIONS) == {"handheld", "walk"}
    for seed in (0, 1, 2):
        room_h, t_h, r_h = motion("handheld", seed)
        room_w, t_w, r_w = motion("walk", seed)
        assert np.array_equal(room_h.box_center, room_w.box_center) and np.array_equal(room_h.room, room_w.room)
        assert t_w > 2 * t_h and r_w < r_h / 2, (seed, t_h, t_w, r_h, r_w)
    with pytest.raises(ValueError, match="camera must be one of"):
        scene_config("drone")
