"""benchmarks/diagnose_planar_head.py's depth contrast: the slope of predicted against true log depth."""

import pytest
import torch
from benchmark_scripts import load_benchmark


def _script():
    return load_benchmark("diagnose_planar_head")


def test_depth_contrast_is_the_exponent_of_a_power_law_and_ignores_scale_and_invalid_pixels():
    """d = s g^a has log d = log s + a log g: the slope is a, whatever s; a constant map has 0;
    pixels outside ``valid`` (here wild values) do not count."""
    contrast = _script().depth_contrast
    gt = torch.rand(3, 1, 6, 8, generator=torch.Generator().manual_seed(0)) * 4 + 0.5
    valid = torch.ones_like(gt, dtype=torch.bool)
    valid[:, :, 0] = False
    exponents = torch.tensor([1.0, 0.5, 2.0]).view(3, 1, 1, 1)
    predicted = torch.tensor([1.0, 7.0, 0.01]).view(3, 1, 1, 1) * gt ** exponents
    predicted = predicted.where(valid, torch.full_like(gt, 1e3))
    assert contrast(predicted, gt, valid) == pytest.approx([1.0, 0.5, 2.0], rel=1e-4)
    assert contrast(torch.full_like(gt, 3.0), gt, valid) == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)


def test_a_run_folder_is_read_from_its_kept_weights_before_its_checkpoint(tmp_path):
    weights = _script().run_weights
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "last.pt").touch()
    assert weights(tmp_path) == tmp_path / "checkpoints" / "last.pt"
    (tmp_path / "model.pt").touch()
    assert weights(tmp_path) == tmp_path / "model.pt"
