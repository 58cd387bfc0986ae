"""Fine-tuning starts (``--init``): depth-only weights, foreign layouts, the disparity head into the
planar head, and errors that name what does not fit."""

from __future__ import annotations

import pytest
import torch

from md2_standin.networks import DepthDecoder as Monodepth2Decoder
from tiny_run import tiny_config, weights

from plnet_plugin.baseline.checkpoint import CheckpointError, save_weights
from plnet_plugin.baseline.decoder import DepthDecoder
from plnet_plugin.baseline.encoder import ResnetEncoder
from plnet_plugin.baseline.initialisation import monodepth2_names
from plnet_plugin.baseline.trainer import Trainer


@pytest.fixture(scope="module")
def trained(tmp_path_factory, video) -> Trainer:
    """A baseline (disparity head) run of 2 steps, its checkpoint written."""
    trainer = Trainer(tiny_config(tmp_path_factory.mktemp("start"), video, max_steps=2))
    trainer.train()
    return trainer


def depth_of(trainer: Trainer, batch: dict) -> torch.Tensor:
    trainer.model.eval()
    with torch.no_grad():
        return trainer.model.depth(batch["color"][:, 0], batch["K"])[0]["depth"]


def test_depth_only_weights_start_a_run_with_a_fresh_pose_network(tmp_path, video, trained, capsys):
    model_pt = save_weights(trained.ckpt_dir / "last.pt", tmp_path / "model.pt")
    tuned = Trainer(tiny_config(tmp_path, video, init=str(model_pt)))
    start = weights(trained.model)
    for key, value in weights(tuned.model).items():
        if key.startswith("depth."):
            assert torch.equal(value, start[key]), key
    fresh = Trainer(tiny_config(tmp_path / "fresh", video, seed=0)).model.state_dict()
    assert all(torch.equal(v, fresh[k]) for k, v in tuned.model.state_dict().items() if k.startswith("pose."))
    assert "pose network: fresh" in capsys.readouterr().err
    tuned.train_step(next(iter(tuned.make_loader(0, 0))))


def test_init_pose_takes_the_pose_network_of_another_file(tmp_path, video, trained):
    model_pt = save_weights(trained.ckpt_dir / "last.pt", tmp_path / "model.pt")
    tuned = Trainer(tiny_config(tmp_path, video, init=str(model_pt), init_pose=str(trained.ckpt_dir / "last.pt")))
    assert all(torch.equal(v, weights(trained.model)[k]) for k, v in weights(tuned.model).items())


def test_pose_weights_continue_the_pose_network_beside_depth_only_weights(tmp_path, video, trained):
    """save_weights(part="pose") + --init-pose: the run continues both networks of the checkpoint,
    from two files that hold one network each."""
    model_pt = save_weights(trained.ckpt_dir / "last.pt", tmp_path / "model.pt")
    pose_pt = save_weights(trained.ckpt_dir / "last.pt", tmp_path / "pose.pt", part="pose")
    assert all(k.startswith("pose.") for k in torch.load(pose_pt, weights_only=False)["model"])
    tuned = Trainer(tiny_config(tmp_path, video, init=str(model_pt), init_pose=str(pose_pt)))
    assert all(torch.equal(v, weights(trained.model)[k]) for k, v in weights(tuned.model).items())
    with pytest.raises(ValueError, match="part"):
        save_weights(trained.ckpt_dir / "last.pt", tmp_path / "x.pt", part="both")


def test_a_disparity_network_goes_into_the_disparity_planar_head_with_the_same_depth(tmp_path, video, trained):
    planar = Trainer(tiny_config(tmp_path, video, method="plnet", planar_param="disparity",
                                 init=str(trained.ckpt_dir / "last.pt")))
    batch = next(iter(planar.make_loader(0, 0)))
    want, got = depth_of(trained, batch), depth_of(planar, batch)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
    head = planar.model.depth.decoder.heads["0"]
    assert head.parameterisation == "disparity" and not head.conv[1].weight[1:].any()
    out = planar.model.depth(batch["color"][:, 0], batch["K"])[0]
    assert set(out) >= {"coeff", "normal"} and torch.isfinite(out["coeff"]).all()


def test_a_disparity_head_is_refused_by_the_planar_head_of_coefficients(tmp_path, video, trained):
    with pytest.raises(CheckpointError, match=r"--planar-param disparity"):
        Trainer(tiny_config(tmp_path, video, method="plnet", init=str(trained.ckpt_dir / "last.pt")))


def test_mismatched_weights_name_a_few_keys_and_the_count(tmp_path, video, trained):
    state = {k: v for k, v in trained.model.state_dict().items() if k.startswith("depth.")}
    dropped = sorted(k for k in state if k.startswith("depth.encoder.layer4"))
    for key in dropped:
        del state[key]
    torch.save(state, tmp_path / "partial.pt")
    with pytest.raises(CheckpointError) as err:
        Trainer(tiny_config(tmp_path, video, init=str(tmp_path / "partial.pt")))
    message = str(err.value)
    assert f"{len(dropped)} missing" in message and f"and {len(dropped) - 3} more" in message
    assert dropped[0].removeprefix("depth.") in message and len(message) < 600


def test_another_depth_range_is_refused(tmp_path, video, trained):
    with pytest.raises(CheckpointError, match="max_depth: file 10.0 vs run 20.0"):
        Trainer(tiny_config(tmp_path, video, max_depth=20.0, init=str(trained.ckpt_dir / "last.pt")))


def test_monodepth2_names_cover_the_bundled_decoder():
    """Every weight of Monodepth2's decoder layout (the convs ModuleList) has a name in the bundled
    decoder, and together they are all of its names."""
    channels = ResnetEncoder(18).num_ch_enc
    theirs = Monodepth2Decoder(channels, scales=range(4)).state_dict()
    ours = DepthDecoder(channels, scales=(0, 1, 2, 3)).state_dict()
    mapped = monodepth2_names({f"decoder.{k.split('decoder.', 1)[1]}": v for k, v in theirs.items()
                               if k.startswith("decoder.")})
    assert set(mapped) == {f"decoder.{k}" for k in ours}


def test_a_monodepth2_model_folder_starts_the_bundled_network(tmp_path, video, trained):
    """encoder.pth + depth.pth in Monodepth2's names (with its extra entries and torchvision's unused
    classifier) load every weight."""
    ours = {k.removeprefix("depth."): v for k, v in trained.model.state_dict().items() if k.startswith("depth.")}
    inverse = {}
    for index in range(10):
        part = f"upconv_{'ab'[index % 2]}.{index // 2}"
        for kind in ("weight", "bias"):
            inverse[f"decoder.{part}.conv.{kind}"] = f"decoder.{index}.conv.conv.{kind}"
    inverse.update({f"decoder.heads.0.conv.{kind}": f"decoder.10.conv.{kind}" for kind in ("weight", "bias")})
    folder = tmp_path / "weights_19"
    folder.mkdir()
    classifier = {"encoder.fc.weight": torch.zeros(1000, 512), "encoder.fc.bias": torch.zeros(1000)}  # torchvision's
    torch.save({**{k: v for k, v in ours.items() if k.startswith("encoder.")}, **classifier, "height": 64, "width": 64,
                "use_stereo": False}, folder / "encoder.pth")
    torch.save({inverse[k]: v for k, v in ours.items() if k.startswith("decoder.")}, folder / "depth.pth")
    tuned = Trainer(tiny_config(tmp_path, video, init=str(folder)))
    start = weights(trained.model)
    assert all(torch.equal(v, start[k]) for k, v in weights(tuned.model).items() if k.startswith("depth."))


def test_fine_tuning_puts_the_consistency_terms_on_from_the_first_step_unless_told_otherwise():
    """The synthetic preset ramps L_pc/L_lc in over 600 steps for an untrained depth; with --init
    the ramp defaults to 0, and a given --prior-warmup is kept."""
    from plnet_plugin.baseline.config import TrainConfig

    assert TrainConfig(dataset="synthetic").resolve().prior_warmup == 600
    assert TrainConfig(dataset="synthetic", init="runs/b/model.pt").resolve().prior_warmup == 0
    assert TrainConfig(dataset="synthetic", init="runs/b/model.pt", prior_warmup=50).resolve().prior_warmup == 50
