"""A cache written by ``plnet priors DATA --out DIR`` is what training and evaluation read."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from plnet_plugin.cli import main as plnet
from plnet_plugin.data import SequenceDataset, SyntheticIndoor, write_synthetic_dataset
from plnet_plugin.evaluation import EvalProtocol, evaluate_model
from plnet_plugin.priors.cache import find_images, write_label_png
from plnet_plugin.priors.layout import MirroredCache, prior_cache_paths
from plnet_plugin.priors.sampler import PriorMaskSampler

H, W = 48, 64


class Flat(nn.Module):
    """A network predicting 2 m everywhere at 48x64."""

    height, width = H, W

    def forward(self, image, K):
        depth = torch.full((image.shape[0], 1, H, W), 2.0)
        return {0: {"depth": depth, "disp": 1 / depth}}


def planted_maps() -> tuple[np.ndarray, np.ndarray]:
    """Maps no extractor gives: planes 5 | 9 (left | right half), line 3 on row 20."""
    plane = np.full((H, W), 5, np.int32)
    plane[:, W // 2 :] = 9
    line = np.zeros((H, W), np.int32)
    line[20, 4:60] = 3
    return plane, line


def plant(images, src=None, out=None) -> None:
    plane, line = planted_maps()
    for image in images:
        seg_path, line_path = prior_cache_paths(image, src, out)
        assert seg_path.is_file()   # plnet priors wrote it: replace it by the planted maps
        write_label_png(seg_path, plane)
        write_label_png(line_path, line)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    for split in ("train", "test"):
        write_synthetic_dataset(root, split, scenes=1, frames=4, height=H, width=W, progress=False)
    out = tmp_path_factory.mktemp("cache")
    assert plnet(["priors", str(root), "--out", str(out), "--workers", "1"]) == 0
    plant(find_images(root), root, out)
    return root, out


def test_priors_out_records_its_source_and_the_sampler_reads_there(data):
    root, out = data
    assert json.loads((out / "priors.json").read_text())["source"] == str(root.absolute())
    assert not list(root.rglob("priors"))   # nothing beside the images
    image = find_images(root)[0]
    assert MirroredCache.open(out).paths(image) == prior_cache_paths(image, root, out)
    reads = SyntheticIndoor(root, frames=3, frame_step=1, prepare=PriorMaskSampler(cache_dir=out))[0]
    assert set(reads["plane_labels"].unique().tolist()) == {5, 9} and set(reads["line_labels"].unique().tolist()) == {0, 3}
    computes = SyntheticIndoor(root, frames=3, frame_step=1, prepare=PriorMaskSampler())[0]
    assert set(computes["plane_labels"].unique().tolist()) != {5, 9}
    with pytest.raises(ValueError, match="priors.json"):
        PriorMaskSampler(cache_dir=root)


def test_training_reads_the_cache_dir(data, tmp_path):
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.trainer import Trainer

    root, out = data
    config = TrainConfig(method="plnet", data=str(root), height=32, width=W, frame_step=1, batch_size=2, augment=False,
                         out=str(tmp_path / "run"), progress=False, device="cpu", prior_cache_dir=str(out))
    sample = Trainer(config).dataset[0]
    assert set(sample["plane_labels"].unique().tolist()) == {5, 9}


def test_evaluation_reads_the_cache_dir_and_the_cache_beside_the_images(data, tmp_path):
    root, out = data
    protocol = EvalProtocol("pseudo-only", structure_labels=("pseudo",), input_resize="bilinear")
    test = SequenceDataset(root, "test", frames=1)

    def instances(**kwargs) -> list[tuple[int, int]]:
        rows = evaluate_model(Flat(), test, protocol=protocol, progress=False, **kwargs)["per_image"]
        return [(row["plane_pseudo_num_instances"], row["line_pseudo_num_instances"]) for row in rows]

    assert instances(prior_cache_dir=out) == [(2, 1)] * len(test)
    computed = instances(prior_cache=tmp_path / "names")
    assert computed != [(2, 1)] * len(test)
    # the cache beside the images (plnet priors without --out) is read without being named
    assert plnet(["priors", str(root / "test"), "--workers", "1"]) == 0
    plant(find_images(root / "test"))
    assert instances(prior_cache=tmp_path / "names") == [(2, 1)] * len(test)
