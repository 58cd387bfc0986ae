"""Encoder, decoder, heads and the photometric loss of the bundled baseline."""

from __future__ import annotations

import pytest
import torch
import torchvision

from plnet_plugin.baseline.decoder import DisparityHead
from plnet_plugin.baseline.encoder import ResnetEncoder
from plnet_plugin.baseline.model import DepthModel
from plnet_plugin.baseline.photometric import (
    PhotometricLoss,
    photometric_error,
    photometric_loss,
    ssim_dissimilarity,
)
from plnet_plugin.baseline.pose import PoseNet

K = torch.tensor([[[40.0, 0, 47.5], [0, 40.0, 31.5], [0, 0, 1]]])


def flat(value: float, shape=(1, 3, 6, 6)) -> torch.Tensor:
    return torch.full(shape, value, dtype=torch.float64)


def rho_flat(a: float, b: float) -> float:
    """rho of two constant images by hand: sigmas are 0, so SSIM = (2ab + C1) / (a^2 + b^2 + C1)."""
    c1 = 0.01**2
    ssim = (2 * a * b + c1) / (a * a + b * b + c1)
    return 0.85 * (1 - ssim) / 2 + 0.15 * abs(a - b)


def test_ssim_is_zero_for_identical_images_and_bounded():
    x = torch.rand(2, 3, 9, 7)
    assert float(ssim_dissimilarity(x, x).abs().max()) < 1e-6
    d = ssim_dissimilarity(x, 1 - x)
    assert float(d.min()) >= 0 and float(d.max()) <= 1 and float(d.mean()) > 0.1


def test_photometric_error_of_flat_images_matches_the_hand_computation():
    err = photometric_error(flat(0.2), flat(0.6))
    assert err.shape == (1, 1, 6, 6)
    torch.testing.assert_close(err, torch.full_like(err, rho_flat(0.2, 0.6)))


def test_sum_mode_adds_per_frame_means_and_min_mode_takes_the_pixel_minimum():
    target = flat(0.5)
    warped = torch.stack([flat(0.7), flat(0.9)], dim=1)
    expected_sum = rho_flat(0.5, 0.7) + rho_flat(0.5, 0.9)
    assert abs(float(photometric_loss(target, warped, mode="sum")) - expected_sum) < 1e-9
    sources = torch.stack([flat(0.05), flat(0.05)], dim=1)  # static sources explain nothing
    assert abs(float(photometric_loss(target, warped, sources, mode="min")) - rho_flat(0.5, 0.7)) < 1e-9
    # per pixel: source 0 right on the left columns, source 1 on the right ones -> min is 0 away from the seam
    left = torch.cat([flat(0.5, (1, 3, 6, 8)), flat(0.9, (1, 3, 6, 8))], dim=-1)
    right = torch.cat([flat(0.9, (1, 3, 6, 8)), flat(0.5, (1, 3, 6, 8))], dim=-1)
    halves = torch.stack([left, right], dim=1)
    wide_target, wide_sources = flat(0.5, (1, 3, 6, 16)), flat(0.05, (1, 2, 3, 6, 16))
    per_pixel_min = photometric_error(halves, wide_target.unsqueeze(1).expand_as(halves)).amin(dim=1)
    assert float(per_pixel_min[..., :7].abs().max()) < 1e-9 and float(per_pixel_min[..., 9:].abs().max()) < 1e-9
    min_loss = photometric_loss(wide_target, halves, wide_sources, mode="min")
    sum_loss = photometric_loss(wide_target, halves, mode="sum")
    assert float(min_loss) < float(sum_loss) / 2  # below the mean error of either frame


def test_auto_masking_ignores_pixels_the_unwarped_source_explains():
    target = torch.rand(1, 3, 8, 8, dtype=torch.float64)
    sources = target.unsqueeze(1).repeat(1, 2, 1, 1, 1)  # a static camera: sources equal the target
    warped = torch.rand(1, 2, 3, 8, 8, dtype=torch.float64)  # a bad warp
    assert float(photometric_loss(target, warped, sources, mode="min")) == 0.0
    assert float(photometric_loss(target, warped, mode="sum")) > 0.1


def test_photometric_rejects_bad_arguments():
    with pytest.raises(ValueError, match="mode"):
        PhotometricLoss("mean")
    with pytest.raises(ValueError, match="needs sources"):
        photometric_loss(flat(0.5), flat(0.5).unsqueeze(1), mode="min")
    with pytest.raises(ValueError, match="warped"):
        photometric_loss(flat(0.5), flat(0.5))


def test_encoder_channels_and_strides():
    enc = ResnetEncoder(18)
    feats = enc(torch.rand(1, 3, 64, 96))
    assert [f.shape[1] for f in feats] == [64, 64, 128, 256, 512]
    assert [f.shape[-1] for f in feats] == [48, 24, 12, 6, 3]
    assert ResnetEncoder(50).num_ch_enc == (64, 256, 512, 1024, 2048)
    with pytest.raises(ValueError, match="num_layers"):
        ResnetEncoder(101)


def test_pretrained_weights_load_from_a_local_file_and_are_never_downloaded(tmp_path):
    with pytest.raises(FileNotFoundError, match="never downloaded"):
        ResnetEncoder(18, pretrained=tmp_path / "resnet18.pth")
    reference = torchvision.models.resnet18(weights=None)
    torch.save(reference.state_dict(), tmp_path / "resnet18.pth")
    enc = ResnetEncoder(18, pretrained=tmp_path / "resnet18.pth")
    torch.testing.assert_close(enc.layer3[0].conv1.weight, reference.layer3[0].conv1.weight)
    pose = PoseNet(18, pretrained=tmp_path / "resnet18.pth")
    w = pose.encoder.conv1.weight
    assert w.shape == (64, 6, 7, 7)
    torch.testing.assert_close(w[:, :3] + w[:, 3:], reference.conv1.weight)
    (tmp_path / "junk.pth").write_bytes(b"not a state dict")
    with pytest.raises(ValueError, match="not a readable state dict"):
        ResnetEncoder(18, pretrained=tmp_path / "junk.pth")


def test_disparity_head_maps_into_the_depth_range():
    head = DisparityHead(4, min_depth=0.5, max_depth=8.0)
    with torch.no_grad():
        head.conv.weight.fill_(1.0)
        out_hi = head(torch.full((1, 4, 5, 5), 100.0))
        out_lo = head(torch.full((1, 4, 5, 5), -100.0))
    torch.testing.assert_close(out_hi["depth"], torch.full((1, 1, 5, 5), 0.5))
    torch.testing.assert_close(out_lo["depth"], torch.full((1, 1, 5, 5), 8.0))
    torch.testing.assert_close(out_hi["disp"] * out_hi["depth"], torch.ones(1, 1, 5, 5))


def test_depth_model_outputs_every_scale_and_validates_input():
    model = DepthModel(64, 96, scales=(0, 1, 2, 3))
    out = model(torch.rand(2, 3, 64, 96), K.expand(2, 3, 3))
    assert sorted(out) == [0, 1, 2, 3]
    for s, head in out.items():
        assert head["depth"].shape == (2, 1, 64 // 2**s, 96 // 2**s)
    with pytest.raises(ValueError, match="multiples of 32"):
        model(torch.rand(1, 3, 60, 96), K)
    with pytest.raises(ValueError, match="K must be"):
        model(torch.rand(2, 3, 64, 96), K)
    with pytest.raises(ValueError, match="multiples of 32"):
        DepthModel(50, 96)


def test_pose_translation_scale_multiplies_only_the_translation():
    """PoseNet(translation_scale=s): the same weights give a translation s / 0.01 times Monodepth2's
    and the same rotation; a scale <= 0 is refused."""
    torch.manual_seed(0)
    reference = PoseNet(18)
    scaled = PoseNet(18, translation_scale=0.1)
    scaled.load_state_dict(reference.state_dict())
    reference.eval(), scaled.eval()
    a, b = torch.rand(2, 3, 64, 64), torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        T0, T1 = reference(a, b), scaled(a, b)
    assert torch.allclose(T0[:, :3, :3], T1[:, :3, :3], atol=1e-6)
    assert torch.allclose(10 * T0[:, :3, 3], T1[:, :3, 3], rtol=1e-4, atol=1e-7)
    with pytest.raises(ValueError, match="translation_scale"):
        PoseNet(18, translation_scale=0.0)
