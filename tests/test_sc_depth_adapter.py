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
        warnings.filterwarnings("ignore", ".*`self.trainer` reference is not registered.*")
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
    with pytest.raises(urllib.error.URLError):                   # outside the block: the libraries' own
        torch.hub.load_state_dict_from_url(url)
    with scd.offline_imagenet_weights():
        with pytest.warns(UserWarning, match="RANDOM WEIGHTS.*resnet18 starts from random weights"):
            state = torch.hub.load_state_dict_from_url(url)     # the pose encoder's path
        assert state.keys() == resnet18().state_dict().keys()
        with pytest.warns(UserWarning, match="cannot download"):
            resnet18(weights="IMAGENET1K_V1")                   # the depth encoder's path
        with pytest.raises(urllib.error.URLError):               # other files: the error as before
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


def test_loggers_without_images_take_them(tmp_path):
    logger = pl.loggers.CSVLogger(tmp_path)
    logger.experiment.add_images("val/img_depth_0", torch.rand(1, 3, 8, 8), 3)
    assert (Path(logger.experiment.log_dir) / "images" / "val_img_depth_0_000003.png").is_file()
    assert pl.LightningModule().logger is None                    # Lightning's own is untouched
    no_logger = scd.with_priors(systems.SC_Depth)(opts()).logger  # logger=False, or no trainer yet
    assert not no_logger and no_logger.experiment.add_images("x", torch.rand(1, 3, 2, 2), 0) is None


def test_lightning_loads_checkpoints_with_the_options_namespace_and_torch_load_still_refuses_it(tmp_path):
    class WithOptions(pl.LightningModule):
        def __init__(self, hparams):
            super().__init__()
            self.save_hyperparameters()
            self.layer = torch.nn.Linear(1, 1)

    torch.save({"state_dict": WithOptions(argparse.Namespace(lr=1e-4)).state_dict(), "pytorch-lightning_version": pl.__version__,
                "hyper_parameters": {"hparams": argparse.Namespace(lr=1e-4)}}, tmp_path / "c.ckpt")
    assert WithOptions.load_from_checkpoint(tmp_path / "c.ckpt").hparams.hparams.lr == 1e-4
    with pytest.raises(Exception, match="argparse.Namespace"):   # the shim is scoped to Lightning's loads
        torch.load(tmp_path / "c.ckpt", weights_only=True)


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
    plain = module(data, extras=False)          # sc_depth_pl's own tuples, in training and validation
    assert len(plain.train_dataloader().dataset[0]) == 3 and len(plain.val_dataset[0]) == 2
    assert "plane_labels" not in plain.train_dataset.dataset[0]


def test_datamodule_sets_the_augmentation_epoch_through_the_sampler(data):
    dm = module(data)
    loader = dm.train_dataloader()
    assert isinstance(loader.sampler, torch.utils.data.DistributedSampler)   # Lightning keeps it under DDP
    loader.sampler.set_epoch(3)
    assert dm.train_dataset.dataset.epoch == 3
    with pytest.raises(ValueError, match="VideosDataModule"):
        scd.DataModule(dataset=None)


# --------------------------------------------------------------------------- with_priors


def batch_of(dm: scd.DataModule) -> tuple:
    dm.setup()
    return next(iter(torch.utils.data.DataLoader(dm.train_dataset, batch_size=2)))


def test_priors_add_plnet_terms_to_the_frameworks_loss_on_the_target_depth(data):
    torch.manual_seed(0)
    system = scd.with_priors(systems.SC_Depth, seed=4)(opts())
    tgt, refs, K, extras = batch = batch_of(module(data))
    loss = system.training_step(batch, 0)
    framework = systems.SC_Depth.training_step(system, (tgt, refs, K), 0)    # same nets, same batch
    image = tgt * 0.225 + 0.45
    expected = pp.PLNetPriors(pp.PriorWeights(cos=0), seed=4)({"depth": system.depth_net(tgt)}, {"K": K, "image": image, **extras})
    assert (loss - framework).item() == pytest.approx(expected["total"].item(), rel=1e-5)
    assert expected["loss/pc"] > 0 and expected["loss/lc"] > 0


def test_without_label_maps_the_priors_come_from_the_unnormalised_target(data):
    torch.manual_seed(0)
    system = scd.with_priors(systems.SC_Depth, seed=1)(opts())
    tgt, refs, K, extras = batch_of(module(data, augment=False))
    loss = system.training_step((tgt, refs, K), 0)                   # sc_depth_pl's own loader: no labels
    framework = systems.SC_Depth.training_step(system, (tgt, refs, K), 0)
    expected = pp.PLNetPriors(pp.PriorWeights(cos=0), seed=1)({"depth": system.depth_net(tgt)}, {"K": K, **extras})
    assert (loss - framework).item() == pytest.approx(expected["total"].item(), rel=1e-5)


@pytest.mark.parametrize("version", ["v1", "v2", "v3"])
def test_each_version_trains_and_logs_the_three_terms_by_name(version, data, tmp_path):
    cls = {"v1": systems.SC_Depth, "v2": systems.SC_DepthV2, "v3": systems.SC_DepthV3}[version]
    pseudo = (lambda sample: sample["depth_gt"]) if version == "v3" else None
    system = scd.with_priors(cls, method="plnet")(opts("--model_version", version))
    run = trainer(tmp_path, max_steps=-1, max_epochs=1, limit_train_batches=2, logger=pl.loggers.CSVLogger(tmp_path))
    run.fit(system, module(data, pseudo_depth=pseudo))
    logged = set(run.logged_metrics)
    assert {"train/plnet_cos", "train/plnet_pc", "train/plnet_lc", "train/total_loss"} <= logged
    assert "val_loss" in logged                                      # validation_epoch_end ran (shim)
    assert run.global_step == 2


def test_plnet_puts_planar_head_on_the_decoder_and_checkpoints_load_for_prediction(data, tmp_path):
    torch.manual_seed(0)
    Plnet = scd.with_priors(systems.SC_Depth, method="plnet", seed=2)
    system = Plnet(opts())
    head = system.depth_net.planar.heads["0"]
    assert head.conv[1].in_channels == 16
    assert all(not p.requires_grad for p in system.depth_net.planar.net.decoder.dispconvs.parameters())
    run = trainer(tmp_path, max_steps=1)
    run.fit(system, module(data))
    run.save_checkpoint(tmp_path / "plnet.ckpt")
    state = system.plnet_priors.get_rng_state()
    tgt, refs, K, _ = batch_of(module(data))
    system.eval()
    with torch.no_grad():
        depth = system.predict_depth(tgt, K)
        rays = pp.pixel_rays(K, H, W)
        expected = system.depth_net.planar(tgt, rays)[0]["depth"]       # PlanarHead's depth from K
    assert torch.allclose(depth, expected)
    loaded = Plnet.load_from_checkpoint(tmp_path / "plnet.ckpt").eval()
    with torch.no_grad():
        assert torch.allclose(loaded.predict_depth(tgt, K), depth)
    assert torch.equal(loaded.plnet_priors.get_rng_state()["state"], state["state"])
    with pytest.raises(ValueError, match="method='plnet'"):
        scd.with_priors(systems.SC_Depth).load_from_checkpoint(tmp_path / "plnet.ckpt")


def test_priors_checkpoints_keep_the_frameworks_keys_and_plain_ones_start_plnet(data, tmp_path):
    system = scd.with_priors(systems.SC_Depth)(opts())
    run = trainer(tmp_path, max_steps=1)
    run.fit(system, module(data))
    run.save_checkpoint(tmp_path / "priors.ckpt")
    with scd.offline_imagenet_weights():
        plain = systems.SC_Depth.load_from_checkpoint(tmp_path / "priors.ckpt")   # strict: same keys
    for key, value in plain.state_dict().items():
        assert torch.equal(value, system.state_dict()[key])
    run = trainer(tmp_path, max_steps=1)
    run.fit(plain, module(data, extras=False))                     # sc_depth_pl's own class and batches
    run.save_checkpoint(tmp_path / "plain.ckpt")
    with pytest.warns(UserWarning, match="head starts untrained"):
        planar = scd.with_priors(systems.SC_Depth, method="plnet").load_from_checkpoint(tmp_path / "plain.ckpt")
    for key, value in plain.depth_net.state_dict().items():
        assert torch.equal(value, planar.depth_net.planar.net.state_dict()[key])


def test_the_consistency_warm_up_follows_the_global_step(data, tmp_path):
    system = scd.with_priors(systems.SC_Depth, warmup=1)(opts())
    logger = pl.loggers.CSVLogger(tmp_path)
    trainer(tmp_path, logger=logger, val_check_interval=None).fit(system, module(data))
    rows = [line.split(",") for line in (Path(logger.log_dir) / "metrics.csv").read_text().splitlines()]
    column = rows[0].index("train/plnet_pc")
    values = [float(row[column]) for row in rows[1:] if row[column]]
    assert values[0] == 0.0 and values[1] > 0                      # factor 0 at step 0, 1 from step 1


@pytest.mark.slow
def test_ddp_with_two_cpu_processes_keeps_the_ranks_in_step(data, tmp_path):
    script = Path(__file__).parent / "scd_standin" / "train_ddp.py"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    done = subprocess.run([sys.executable, str(script), str(data), str(tmp_path)], env=env, capture_output=True,
                          text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    ranks = [torch.load(tmp_path / f"rank{r}.pt") for r in (0, 1)]
    assert [r["world_size"] for r in ranks] == [2, 2]
    assert len(ranks[0]["sums"]) == len(ranks[1]["sums"]) == 2
    assert ranks[0]["sums"] != ranks[1]["sums"]                       # each rank trains on its own shard
    assert torch.equal(ranks[0]["params"], ranks[1]["params"])        # gradients were averaged
