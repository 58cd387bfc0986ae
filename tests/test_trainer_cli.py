"""``plnet train``: config file + overrides, ``python -m plnet_plugin train``, SIGKILL and resume."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from test_train_safety import wait_for_steps
from tiny_run import HEIGHT, WIDTH, write_tiny_video

from plnet_plugin.baseline.checkpoint import load_checkpoint
from plnet_plugin.baseline.cli import add_arguments
from plnet_plugin.baseline.config import TrainConfig, config_from_args


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(argv)


def test_file_values_are_overridden_by_flags_and_presets_fill_the_rest(tmp_path):
    (tmp_path / "run.yaml").write_text("method: baseline\nw_pc: 2.0\nbatch_size: 3\nscales: [0, 1]\n")
    args = parse(["--config", str(tmp_path / "run.yaml"), "--batch-size", "5", "--photometric", "sum",
                  "--plugin", "a.b", "--plugin", "c", "--no-augment"])
    cfg = config_from_args(args, args.config)
    assert (cfg.method, cfg.batch_size, cfg.w_pc, cfg.photometric, cfg.scales) == ("baseline", 5, 2.0, "sum", [0, 1])
    assert (cfg.head, cfg.w_smooth, cfg.w_lc, cfg.augment, cfg.plugins) == ("disparity", 0.001, 0.0, False, ["a.b", "c"])
    assert cfg.out == str(Path("runs") / "baseline")


def test_nyu_defaults_are_the_papers_schedule():
    cfg = config_from_args(parse(["--dataset", "nyu", "--data", "/x"]))
    assert (cfg.height, cfg.width, cfg.batch_size, cfg.lr, cfg.epochs, cfg.lr_decay_epochs, cfg.lr_gamma) == (
        288, 384, 12, 1e-4, 20, [15], 0.1,
    )
    assert (cfg.frame_step, cfg.frames, cfg.num_layers, cfg.method) == (10, 3, 18, "plnet")


def test_bad_settings_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="height must be a positive multiple of 32"):
        TrainConfig(height=100).resolve()
    with pytest.raises(ValueError, match="unknown config keys \\['lerning_rate'\\]"):
        TrainConfig.from_dict({"lerning_rate": 1})
    (tmp_path / "bad.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="must hold a mapping"):
        TrainConfig.from_file(tmp_path / "bad.json")
    with pytest.raises(SystemExit):
        parse(["--frames", "4"])


def run_cli(args: list[str], **kwargs) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "plnet_plugin", "train", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kwargs)


def test_sigkill_mid_run_leaves_a_valid_checkpoint_and_resume_finishes(tmp_path):
    data = write_tiny_video(tmp_path / "video")
    run = tmp_path / "run"
    common = ["--data", str(data), "--height", str(HEIGHT), "--width", str(WIDTH), "--frame-step", "1",
              "--batch-size", "2", "--method", "baseline", "--device", "cpu", "--no-progress",
              "--save-every", "1", "--log-every", "1", "--out", str(run)]
    child = run_cli([*common, "--max-steps", "200"])
    metrics = run / "metrics.jsonl"
    wait_for_steps(child, metrics, 3)
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert child.returncode == -signal.SIGKILL
    ckpt = load_checkpoint(run / "checkpoints" / "last.pt")
    killed_at = ckpt["step"]
    assert killed_at >= 2
    resumed = run_cli([*common, "--max-steps", str(killed_at + 2), "--resume"])
    output, _ = resumed.communicate(timeout=180)
    assert resumed.returncode == 0, output
    assert f"done: step {killed_at + 2}" in output
    assert load_checkpoint(run / "checkpoints" / "last.pt")["step"] == killed_at + 2
    steps = [json.loads(line)["step"] for line in metrics.read_text().splitlines()]
    assert steps[-2:] == [killed_at + 1, killed_at + 2]
    assert not list((run / "checkpoints").glob(".*.tmp"))
    assert (run / "checkpoints" / "step_0000001.pt").is_file()


def test_cli_reports_a_corrupt_checkpoint(tmp_path, capsys):
    from plnet_plugin import cli

    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    (tmp_path / "run" / "checkpoints" / "last.pt").write_bytes(b"\x00garbage")
    argv = ["train", "--data", str(write_tiny_video(tmp_path / "v")), "--height", "64", "--width", "64",
            "--frame-step", "1", "--batch-size", "2", "--out", str(tmp_path / "run"), "--resume",
            "--device", "cpu", "--method", "baseline"]
    assert cli.main(argv) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert error[-1].startswith("plnet train: error: checkpoint") and "corrupt" in error[-1]


def test_amp_and_cuda_need_a_gpu(tmp_path):
    import torch

    from plnet_plugin.baseline.runtime import resolve_device
    from plnet_plugin.baseline.trainer import Trainer

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(ValueError, match="--amp needs a CUDA device"):
        Trainer(TrainConfig(amp=True, device="cpu", data=str(tmp_path)))
    with pytest.raises(ValueError, match="CUDA is not available"):
        resolve_device("cuda")
    assert resolve_device("auto").type == "cpu"
