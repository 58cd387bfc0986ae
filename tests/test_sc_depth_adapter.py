"""The SC-Depth (Lightning) adapter against a stand-in of sc_depth_pl (tests/scd_standin)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import urllib.error
import warnings
from pathlib import Path

import pytest
import torch

pl = pytest.importorskip("pytorch_lightning")

import plnet_plugin as pp  # noqa: E402
from plnet_plugin.adapters import sc_depth as scd  # noqa: E402
from plnet_plugin.data import write_synthetic_dataset  # noqa: E402
from plnet_plugin.priors.sampler import image_to_uint8  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))   # as a user puts their checkout on the path
scd.apply_compat_shims()

from scd_standin import systems  # noqa: E402
from scd_standin.config import get_opts  # noqa: E402

H, W = 64, 96


def offline(*args, **kwargs):
    raise urllib.error.URLError("no network in the tests")


@pytest.fixture(autouse=True)
def no_downloads(monkeypatch, tmp_path):
    """The stand-in's encoders default to ImageNet weights: the tests run offline with an empty cache."""
    monkeypatch.setattr(torch.hub, "download_url_to_file", offline)
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch_home"))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "cannot download the ImageNet weights")
        warnings.filterwarnings("ignore", ".*does not have many workers.*")
        warnings.filterwarnings("ignore", ".*GPU available but not used.*")
        yield


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("synthetic")
    write_synthetic_dataset(root, "train", scenes=1, frames=10, height=H, width=W, progress=False)
    write_synthetic_dataset(root, "test", scenes=1, frames=7, height=H, width=W, progress=False)
    return root


def opts(*args: str) -> argparse.Namespace:
    return get_opts(["--dataset_name", "tum", *args])


def trainer(tmp_path, **kwargs) -> pl.Trainer:
    settings = dict(
        accelerator="cpu", devices=1, max_steps=2, limit_val_batches=1, num_sanity_val_steps=0,
        enable_progress_bar=False, enable_model_summary=False, default_root_dir=str(tmp_path), log_every_n_steps=1,
    )
    return pl.Trainer(**{**settings, **kwargs})


def module(data, **kwargs) -> scd.DataModule:
    return scd.DataModule("synthetic", data=data, height=H, width=W, batch_size=2, num_workers=0, frame_step=2, **kwargs)


# --------------------------------------------------------------------------- shims


def test_shims_are_idempotent_and_keep_imagenet_weights_offline_safe(tmp_path):
    from torchvision.models import ResNet18_Weights, resnet, resnet18

    assert scd.apply_compat_shims() == ()   # the module import above applied them all
    url = ResNet18_Weights.IMAGENET1K_V1.url
    assert resnet.model_urls["resnet18"] == url
    with pytest.warns(UserWarning, match="resnet18 starts from random weights"):
        state = torch.hub.load_state_dict_from_url(url)         # the pose encoder's path
    assert state.keys() == resnet18().state_dict().keys()
    with pytest.warns(UserWarning, match="cannot download"):
        resnet18(weights="IMAGENET1K_V1")                       # the depth encoder's path
    with pytest.raises(urllib.error.URLError):                   # other files: the error as before
        torch.hub.load_state_dict_from_url("https://example.invalid/other.pth")
    cached = {"marker": torch.arange(3)}
    folder = Path(torch.hub.get_dir()) / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    torch.save(cached, folder / Path(url).name)
    assert torch.equal(torch.hub.load_state_dict_from_url(url)["marker"], cached["marker"])   # a cached file loads


def test_lightning2_runs_validation_epoch_end_with_the_step_outputs(tmp_path):
    seen = []

    class OldStyle(pl.LightningModule):          # defined after the shims, like the checkout's classes
        def __init__(self):
            super().__init__()
            self.layer = torch.nn.Linear(1, 1)

        def training_step(self, batch, batch_idx):
            return self.layer(batch[0]).sum()

        def validation_step(self, batch, batch_idx):
            return {"value": float(batch[0].sum())}

        def validation_epoch_end(self, outputs):
            seen.append([o["value"] for o in outputs])

        def configure_optimizers(self):
            return torch.optim.SGD(self.parameters(), lr=0.1)

    loader = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(torch.arange(3.0)[:, None]), batch_size=1)
    trainer(tmp_path, max_steps=-1, max_epochs=1, limit_train_batches=1, limit_val_batches=3).fit(OldStyle(), loader, loader)
    assert seen == [[0.0, 1.0, 2.0]]


def test_csv_logger_takes_images_and_checkpoints_keep_the_options_namespace(tmp_path):
    logger = pl.loggers.CSVLogger(tmp_path)
    logger.experiment.add_images("val/img_depth_0", torch.rand(1, 3, 8, 8), 3)
    assert (Path(logger.experiment.log_dir) / "images" / "val_img_depth_0_000003.png").is_file()
    torch.save({"hyper_parameters": {"hparams": argparse.Namespace(lr=1e-4)}}, tmp_path / "c.ckpt")
    assert torch.load(tmp_path / "c.ckpt", weights_only=True)["hyper_parameters"]["hparams"].lr == 1e-4


# --------------------------------------------------------------------------- data


def test_datamodule_serves_sc_depth_batches_with_labels_that_follow_the_flip(data):
    dm = module(data, val_mode="depth")
    dm.setup()
    reader = dm.train_dataset.dataset
    flipped = next(i for i in range(len(reader)) if reader[i]["flipped"])
    tgt, refs, K, extras = dm.train_dataset[flipped]
    sample = reader[flipped]
    assert torch.allclose(tgt * 0.225 + 0.45, sample["color_aug"][0], atol=1e-6)   # sc_depth_pl's Normalize
    assert len(refs) == 2 and torch.allclose(refs[1] * 0.225 + 0.45, sample["color_aug"][2], atol=1e-6)
    assert torch.equal(K, sample["K"])
    # the labels are those of the un-flipped frame, mirrored with it
    plane, line = pp.PriorMaskSampler().labels(image_to_uint8(sample["color"][0].flip(-1)))
    assert torch.equal(extras["plane_labels"], torch.from_numpy(plane).long().flip(-1))
    assert torch.equal(extras["line_labels"], torch.from_numpy(line).long().flip(-1))
    tgt, depth, extras = dm.val_dataset[0]
    assert depth.shape == (H, W) and extras["K"].shape == (3, 3)
    assert len(module(data, labels=False).train_dataloader().dataset[0]) == 3   # sc_depth_pl's own tuple


def test_datamodule_sets_the_augmentation_epoch_through_the_sampler(data):
    dm = module(data)
    loader = dm.train_dataloader()
    assert isinstance(loader.sampler, torch.utils.data.DistributedSampler)   # Lightning keeps it under DDP
    loader.sampler.set_epoch(3)
    assert dm.train_dataset.dataset.epoch == 3
    with pytest.raises(ValueError, match="VideosDataModule"):
        scd.DataModule(dataset=None)
