"""The Monodepth2-family adapter against a stand-in trainer (tests/md2_standin) with Monodepth2's structure."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from PIL import Image
from torch.utils.data import DataLoader, Dataset

import plnet_plugin as pp
from plnet_plugin.adapters import monodepth2 as md2

sys.path.insert(0, str(Path(__file__).parent))   # as a user puts their checkout on the path
md2.apply_compat_shims()

from md2_standin import networks  # noqa: E402
from md2_standin.layers import disp_to_depth  # noqa: E402
from md2_standin.trainer import Trainer, make_options  # noqa: E402

H = W = 64


class PlaneSamples(Dataset):
    """Sample dicts (docs/architecture.md) of random frames with block label maps."""

    def __init__(self, length: int = 4, offsets=(-1, 1), labels: bool = True):
        self.length, self.offsets, self.labels = length, tuple(offsets), labels

    def __len__(self):
        return self.length

    def __getitem__(self, index):
        g = torch.Generator().manual_seed(index)
        color = F.interpolate(torch.rand(1 + len(self.offsets), 3, H // 8, W // 8, generator=g), (H, W), mode="bilinear")
        sample = {
            "color": color,
            "color_aug": (color * 1.1).clamp(0, 1),
            "K": torch.tensor([[40.0, 0, 31.5], [0, 40.0, 31.5], [0, 0, 1]]),
            "offsets": torch.tensor(self.offsets),
            "image_path": f"frame{index}.png",
            "index": index,
        }
        if self.labels:
            planes = torch.ones(H, W, dtype=torch.long)
            planes[: H // 2] = 2
            lines = torch.zeros(H, W, dtype=torch.long)
            lines[H // 2, 4:60] = 1
            sample.update(plane_labels=planes, line_labels=lines)
        return sample


def make_trainer(**options) -> Trainer:
    torch.manual_seed(0)
    return Trainer(make_options(**options))


def test_compat_shims_restore_what_monodepth2_calls():
    from torchvision.models import ResNet18_Weights, resnet
    from torchvision.transforms import ColorJitter
    from torchvision.transforms import functional as TF

    assert md2.apply_compat_shims() == ()   # idempotent: the module import above applied them
    assert Image.ANTIALIAS == Image.LANCZOS
    assert resnet.model_urls["resnet18"] == ResNet18_Weights.IMAGENET1K_V1.url

    image = Image.fromarray(np.random.default_rng(0).integers(0, 255, (8, 8, 3), dtype=np.uint8))
    params = ColorJitter.get_params((1.5, 1.5), None, None, None)
    order, brightness, contrast, saturation, hue = params   # torchvision's tuple form still unpacks
    assert sorted(order.tolist()) == [0, 1, 2, 3] and brightness == 1.5 and contrast is None
    assert np.array_equal(np.asarray(params(image)), np.asarray(TF.adjust_brightness(image, 1.5)))
    scalar_form = ColorJitter.get_params(0.2, 0.2, 0.2, 0.1)   # older forks pass scalars
    assert 0.8 <= scalar_form[1] <= 1.2 and -0.1 <= scalar_form[4] <= 0.1
    assert isinstance(scalar_form(image), Image.Image)
    assert isinstance(ColorJitter(0.2, 0.2, 0.2, 0.1)(image), Image.Image)   # torchvision's own use unbroken

    iterator = iter(DataLoader(list(range(3)), batch_size=1))
    assert iterator.next().item() == 0 and next(iterator).item() == 1


def test_depth_to_disp_inverts_the_trainers_disp_to_depth():
    depth = torch.tensor([0.05, 0.1, 1.0, 7.5, 100.0, 1e4]).view(1, 1, 2, 3)
    _, back = disp_to_depth(md2.depth_to_disp(depth, 0.1, 100.0), 0.1, 100.0)
    torch.testing.assert_close(back, depth, rtol=1e-5, atol=0)
    with pytest.raises(ValueError, match="min_depth"):
        md2.depth_to_disp(depth, 1.0, 0.5)


def test_inputs_follow_monodepth2s_keys_scales_and_frame_ids():
    inputs = md2.Monodepth2Inputs(PlaneSamples(offsets=(-2, 2)), [0, -1, 1], frame_step=2, num_scales=4)[1]
    sample = PlaneSamples(offsets=(-2, 2))[1]
    assert all(isinstance(v, torch.Tensor) for v in inputs.values())   # the trainer calls .to() on each
    torch.testing.assert_close(inputs[("color", -1, 0)], sample["color"][1])
    torch.testing.assert_close(inputs[("color_aug", 1, 0)], sample["color_aug"][2])
    for s in range(4):
        size = (H // 2**s, W // 2**s)
        assert inputs[("color", 0, s)].shape == (3, *size) and inputs[("color_aug", -1, s)].shape == (3, *size)
        K = inputs[("K", s)]
        assert K.shape == (4, 4) and K[0, 0] == 40.0 / 2**s and K[0, 2] == 31.5 / 2**s
        torch.testing.assert_close(inputs[("inv_K", s)] @ K, torch.eye(4))
        torch.testing.assert_close(inputs[("rays", s)], pp.pixel_rays(K[:3, :3], *size)[0])
    assert inputs["plane_labels"].dtype == torch.int64 and "image_path" not in inputs
    with pytest.raises(ValueError, match="trainer expects 32x64"):
        md2.Monodepth2Inputs(PlaneSamples(), [0, -1, 1], frame_step=1, size=(32, 64))[0]
    with pytest.raises(ValueError, match="offset -3"):
        md2.Monodepth2Inputs(PlaneSamples(offsets=(-2, 2)), [0, -1, 1], frame_step=3)[0]


def test_plnet_trainer_depth_is_planar_head_depth_and_losses_add_the_priors():
    trainer = make_trainer()
    attachment = md2.attach(trainer, dataset=(PlaneSamples(), PlaneSamples(2)), frame_step=1)
    assert trainer.plnet is attachment and trainer.models["depth"] is attachment.decoder
    assert trainer.opt.disparity_smoothness == 0.0
    inputs = next(iter(trainer.train_loader))
    outputs, losses = trainer.process_batch(inputs)

    torch.testing.assert_close(outputs[("depth", 0, 0)], outputs[("planar_depth", 0)], rtol=1e-5, atol=0)
    for s in (1, 2, 3):   # the trainer upsamples disp; that is bilinear upsampling of inverse depth
        inverse = F.interpolate(1 / outputs[("planar_depth", s)], (H, W), mode="bilinear", align_corners=False)
        torch.testing.assert_close(outputs[("depth", 0, s)], 1 / inverse, rtol=1e-5, atol=0)

    assert {"loss/cos", "loss/pc", "loss/lc", "loss/0", "loss/3"} <= set(losses)
    own = Trainer.compute_losses(trainer, inputs, outputs)["loss"]   # the class's method, unpatched
    priors = losses["loss/cos"] + losses["loss/pc"] + losses["loss/lc"]
    assert torch.allclose(losses["loss"], own + priors, rtol=1e-5, atol=1e-6)
    assert losses["loss/pc"].item() > 0 and losses["loss/lc"].item() > 0


def test_warmup_follows_the_trainers_step():
    trainer = make_trainer()
    md2.attach(trainer, dataset=(PlaneSamples(), PlaneSamples(2)), frame_step=1, warmup_steps=4)
    inputs = next(iter(trainer.train_loader))
    outputs, _ = trainer.process_batch(inputs)
    terms = {}
    for step in (0, 1, 4):
        trainer.step = step
        trainer.plnet.generator.manual_seed(0)   # the same point sets at every step
        with torch.no_grad():
            terms[step] = trainer.compute_losses(inputs, outputs)
    for name in ("loss/pc", "loss/lc"):
        assert terms[0][name].item() == 0.0 and terms[4][name].item() > 0
        torch.testing.assert_close(terms[1][name], terms[4][name] / 4)
    torch.testing.assert_close(terms[0]["loss/cos"], terms[4]["loss/cos"], rtol=0, atol=0)


def test_line_sides_reach_the_attached_priors():
    paper = md2.attach(make_trainer(), dataset=(PlaneSamples(), PlaneSamples(2)), frame_step=1)
    sided = md2.attach(make_trainer(), dataset=(PlaneSamples(), PlaneSamples(2)), frame_step=1, line_sides="split")
    assert (paper.priors.line_sides, sided.priors.line_sides) == ("both", "split")


def test_plnet_train_runs_the_trainers_own_loop_and_updates_the_heads():
    trainer = make_trainer()
    attachment = md2.attach(trainer, dataset=(PlaneSamples(), PlaneSamples(2)), frame_step=1)
    heads = [p.detach().clone() for p in attachment.decoder.planar.heads.parameters()]
    dispconv = trainer.models["depth"].planar.net.convs[("dispconv", 0)].conv.weight.detach().clone()
    trainer.train()   # one epoch of 2 steps; logs and validates (val_iter.next()) on the first
    assert [entry for entry in trainer.logged["train"] if {"loss/cos", "loss/pc", "loss/lc"} <= set(entry)]
    assert trainer.logged["val"] and all(np.isfinite(v) for e in trainer.logged["val"] for v in e.values())
    after = list(attachment.decoder.planar.heads.parameters())
    assert all(not torch.equal(a, b) for a, b in zip(heads, after))
    assert torch.equal(dispconv, trainer.models["depth"].planar.net.convs[("dispconv", 0)].conv.weight)
    assert trainer.num_total_steps == 4 // 2


def test_baseline_keeps_monodepth2s_network_and_losses_on_our_data():
    trainer = make_trainer()
    decoder = trainer.models["depth"]
    md2.attach(trainer, dataset=(PlaneSamples(labels=False), PlaneSamples(2, labels=False)), method="baseline")
    assert trainer.models["depth"] is decoder and "compute_losses" not in vars(trainer)
    assert trainer.opt.disparity_smoothness == 1e-3
    assert isinstance(trainer.train_loader.dataset, md2.Monodepth2Inputs)
    outputs, losses = trainer.process_batch(next(iter(trainer.train_loader)))
    assert set(losses) == {"loss", "loss/0", "loss/1", "loss/2", "loss/3"}
    trainer.train()
    assert trainer.logged["train"]


def test_named_synthetic_dataset_feeds_the_trainer(tmp_path):
    from plnet_plugin.data import write_synthetic_dataset
    from plnet_plugin.data.sequence import SYNTHETIC_FRAME_STEP

    frames = 2 * SYNTHETIC_FRAME_STEP + 4   # four three-frame clips at the reader's default step
    for split in ("train", "test"):
        write_synthetic_dataset(tmp_path, split, scenes=1, frames=frames, height=H, width=W, progress=False)
    trainer = make_trainer()
    attachment = md2.attach(trainer, dataset="synthetic", data=tmp_path)
    assert len(attachment.train_dataset) == 4 and attachment.train_dataset.frame_step == SYNTHETIC_FRAME_STEP
    inputs = next(iter(trainer.train_loader))
    assert inputs[("color", -1, 0)].shape == (2, 3, H, W) and inputs["line_labels"].shape == (2, H, W)
    _, losses = trainer.process_batch(inputs)
    assert torch.isfinite(losses["loss"]) and {"loss/cos", "loss/pc", "loss/lc"} <= set(losses)


def test_named_dataset_follows_the_trainers_frame_ids(tmp_path):
    """The paper's ``--frame_ids 0 -2 2``: the reader is built with sources at ±2k, not ±k."""
    from plnet_plugin.data import SyntheticIndoor, write_synthetic_dataset
    from plnet_plugin.data.sequence import SYNTHETIC_FRAME_STEP

    k = SYNTHETIC_FRAME_STEP
    frames = 4 * k + 2   # two targets with sources at -2k and +2k
    for split in ("train", "test"):
        write_synthetic_dataset(tmp_path, split, scenes=1, frames=frames, height=H, width=W, progress=False)
    trainer = make_trainer(frame_ids=[0, -2, 2])
    attachment = md2.attach(trainer, dataset="synthetic", data=tmp_path, method="baseline")
    assert attachment.train_dataset.dataset.offsets == (-2 * k, 2 * k) and len(attachment.train_dataset) == 2
    inputs = attachment.train_dataset[0]
    plain = SyntheticIndoor(tmp_path, "train", height=H, width=W, frame_step=2 * k)[0]   # the same clip, by hand
    torch.testing.assert_close(inputs[("color", -2, 0)], plain["color"][1])
    torch.testing.assert_close(inputs[("color", 2, 0)], plain["color"][2])
    _, losses = trainer.process_batch(next(iter(trainer.train_loader)))
    assert torch.isfinite(losses["loss"])
    frame_step = md2.attach(make_trainer(frame_ids=[0, -1, 2]), dataset="synthetic", data=tmp_path, frame_step=2,
                            method="baseline").train_dataset
    assert frame_step.dataset.offsets == (-2, 4) and frame_step.frame_step == 2


def test_named_folder_dataset_with_plnet_priors_feeds_the_trainer(tmp_path):
    rng = np.random.default_rng(0)
    for i in range(6):   # a textured two-wall picture drifting right by one pixel per frame
        image = np.zeros((H, W + 8, 3), np.uint8)
        image[:, : W // 2 + 4] = (180, 90, 40)
        image[:, W // 2 + 4 :] = (40, 120, 200)
        image = np.clip(image + rng.integers(0, 20, image.shape), 0, 255).astype(np.uint8)
        Image.fromarray(image[:, i : i + W]).save(tmp_path / f"{i:04d}.png")
    (tmp_path / "intrinsics.txt").write_text(f"40 40 31.5 31.5 {W} {H}\n")
    trainer = make_trainer()
    attachment = md2.attach(trainer, dataset="folder", data=tmp_path, frame_step=1)
    assert len(attachment.train_dataset) == 4 and trainer.num_total_steps == 2
    inputs = next(iter(trainer.train_loader))
    assert inputs["plane_labels"].shape == (2, H, W) and inputs["plane_labels"].max() > 0   # from PriorMaskSampler
    assert inputs[("color", 1, 0)].shape == (2, 3, H, W) and inputs[("K", 2)].shape == (2, 4, 4)
    _, losses = trainer.process_batch(inputs)
    assert torch.isfinite(losses["loss"]) and losses["loss/pc"].item() > 0


def test_own_loaders_without_labels_need_extract_labels():
    trainer = make_trainer()   # keeps the stand-in's own loader: K per scale, no labels, no rays
    md2.attach(trainer, dataset=None)
    with pytest.raises(ValueError, match="extract_labels=True"):
        trainer.process_batch(next(iter(trainer.train_loader)))
    trainer = make_trainer()
    md2.attach(trainer, dataset=None, extract_labels=True)
    _, losses = trainer.process_batch(next(iter(trainer.train_loader)))
    assert {"loss/cos", "loss/pc", "loss/lc"} <= set(losses) and torch.isfinite(losses["loss"])


def test_decoder_discovery_and_errors():
    encoder = networks.ResnetEncoder(18, False)
    decoder = md2.PlanarDisparityDecoder(networks.DepthDecoder(encoder.num_ch_enc, [0, 2]), [0, 2], 0.1, 10.0)
    assert set(decoder.planar.feature_modules) == {0, 2}
    features = encoder(torch.rand(1, 3, H, W))
    with pytest.raises(RuntimeError, match="needs rays"):
        decoder(features)
    K = torch.tensor([[[40.0, 0, 31.5], [0, 40.0, 31.5], [0, 0, 1]]])
    rays = {s: pp.pixel_rays(pp.scale_intrinsics(K, 2**-s, 2**-s), H // 2**s, W // 2**s) for s in (0, 2)}
    out = decoder(features, rays)
    assert out[("disp", 2)].shape == (1, 1, H // 4, W // 4) and out[("coeff", 0)].shape == (1, 3, H, W)
    with pytest.raises(ValueError, match="no Monodepth2 'convs'"):
        md2.PlanarDisparityDecoder(torch.nn.Conv2d(3, 1, 1), [0], 0.1, 10.0)

    trainer = make_trainer()
    with pytest.raises(ValueError, match="method"):
        md2.attach(trainer, dataset=None, method="p2net")
    with pytest.raises(ValueError, match="smaller than opt.batch_size"):
        md2.attach(trainer, dataset=(PlaneSamples(1), PlaneSamples(1)))
    with pytest.raises(ValueError, match="needs data="):
        md2.attach(trainer, dataset="synthetic")
    md2.attach(trainer, dataset=(PlaneSamples(), PlaneSamples(2)))
    with pytest.raises(ValueError, match="already"):
        md2.attach(trainer, dataset=None)


def test_adapter_imports_nothing_from_monodepth2():
    import ast

    files = sorted(Path(md2.__file__).parent.glob("*.py"))
    assert len(files) > 1  # the package, not one module
    imported = set()
    for tree in (ast.parse(path.read_text()) for path in files):
        imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
        imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    allowed = {"__future__", "collections", "dataclasses", "torch", "torchvision", "PIL", "plnet_plugin"}
    assert {name.split(".")[0] for name in imported} <= allowed, imported
