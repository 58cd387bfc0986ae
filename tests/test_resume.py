"""``--resume`` continues the run that is there: the stored settings are the base, only the fields
that compute nothing may change, any other difference is refused before anything is built, and
``metrics.jsonl`` keeps each step once."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from test_cli_errors import assert_one_line_error, run
from test_train_safety import common
from tiny_run import tiny_config

from plnet_plugin import cli
from plnet_plugin.baseline.checkpoint import CheckpointError, load_checkpoint
from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.resume import RESUMABLE_FIELDS, truncate_metrics
from plnet_plugin.baseline.trainer import Trainer


def files_of(out: Path) -> dict:
    return {p.relative_to(out): p.stat().st_mtime_ns for p in sorted(out.rglob("*")) if p.is_file()}


def test_resume_keeps_the_stored_settings_and_takes_only_the_step_budget(video, tmp_path, capsys):
    out = tmp_path / "run"
    status, err = run(["train", *common(video, out), "--steps", "2", "--lr", "3e-4", "--w-smooth", "0.01",
                       "--frames", "3"], capsys)
    assert status == 0, err
    status, err = run(["train", "--out", str(out), "--resume", "--steps", "3", "--no-progress"], capsys)
    assert status == 0, err
    assert "steps 3-3" in err and str(video) in err                   # the run's data, not the default set
    config = TrainConfig.from_file(out / "config.yaml")
    assert (config.data, config.batch_size, config.lr, config.w_smooth, config.method) == (
        str(video), 2, 3e-4, 0.01, "baseline")
    assert config.max_steps == 3
    ckpt = load_checkpoint(out / "checkpoints" / "last.pt")
    assert ckpt["step"] == 3 and TrainConfig.from_dict(ckpt["config"]) == config
    assert [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3]


def test_a_changed_setting_is_refused_in_one_line_naming_both_values_before_anything_is_written(
        video, tmp_path, capsys):
    out = tmp_path / "run"
    status, err = run(["train", *common(video, out), "--steps", "1", "--lr", "3e-4"], capsys)
    assert status == 0, err
    before = files_of(out)
    status, err = run(["train", "--out", str(out), "--resume", "--steps", "4", "--lr", "1e-3", "--batch-size", "3",
                       "--log-every", "2", "--num-workers", "0", "--device", "cpu"], capsys)
    assert_one_line_error(status, err, "train", "lr: checkpoint 0.0003 vs run 0.001",
                          "batch_size: checkpoint 2 vs run 3", "--init")
    assert "log_every" not in err.split("differ from it:")[1].split(";")[0]
    assert files_of(out) == before
    (tmp_path / "other.yaml").write_text("w_smooth: 0.5\n")          # a config file's keys count as given
    status, err = run(["train", "--out", str(out), "--resume", "--config", str(tmp_path / "other.yaml")], capsys)
    assert_one_line_error(status, err, "train", "w_smooth: checkpoint 0.001 vs run 0.5")
    status, err = run(["train", *common(video, out), "--steps", "2", "--resume", "--lr", "3e-4"], capsys)
    assert status == 0, err                                           # the same values, typed again, are no change


def test_a_resume_naming_the_runs_data_relatively_or_through_a_link_is_the_same_data(
        video, tmp_path, capsys, monkeypatch):
    """``--data`` is compared as a real path: the folder the checkpoint names, given again as a
    relative path or through a symbolic link, is no change; another folder is."""
    out = tmp_path / "run"
    status, err = run(["train", *common(video, out), "--steps", "1"], capsys)
    assert status == 0, err
    (tmp_path / "link").symlink_to(video, target_is_directory=True)
    monkeypatch.chdir(video.parent)
    for named in (tmp_path / "link", Path(video.name)):
        status, err = run(["train", "--out", str(out), "--resume", "--data", str(named), "--steps", "2",
                           "--no-progress"], capsys)
        assert status == 0, err
    other = tmp_path / "other"
    other.mkdir()
    status, err = run(["train", "--out", str(out), "--resume", "--data", str(other), "--steps", "3"], capsys)
    assert_one_line_error(status, err, "train", "data: checkpoint")


def test_the_trainer_refuses_a_resume_with_other_settings_before_building_the_data(video, tmp_path):
    Trainer(tiny_config(tmp_path, video, max_steps=1)).train()

    def no_data(prepare):
        raise AssertionError("the dataset was built")

    with pytest.raises(CheckpointError, match=r"differ from it: lr: checkpoint 0.0001 vs run 0.001; a resume"):
        Trainer(tiny_config(tmp_path, video, lr=1e-3, max_steps=2), make_dataset=no_data, resume="last")
    free = {"max_steps": 2, "log_every": 3, "save_every": 7, "keep_checkpoints": 1, "num_workers": 0,
            "max_nonfinite": 3, "tensorboard": False, "progress": False, "epochs": 9}
    assert set(free) < set(RESUMABLE_FIELDS)
    assert Trainer(tiny_config(tmp_path, video, **free), resume="last").step == 1


def test_help_of_train_says_which_flags_a_resume_may_change(capsys):
    with pytest.raises(SystemExit):
        cli.main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "only --steps, --epochs, --log-every, --save-every, --progress, --num-workers, --device" in text


def test_metrics_past_the_checkpoint_and_a_cut_line_are_dropped_on_resume(tmp_path):
    path = tmp_path / "metrics.jsonl"
    path.write_text("".join(json.dumps({"step": s, "loss": 1.0}) + "\n" for s in (1, 2, 3, 4)) + '{"step": 5, "lo')
    assert truncate_metrics(path, 2) == 3
    assert [json.loads(line)["step"] for line in path.read_text().splitlines()] == [1, 2]
    assert truncate_metrics(path, 2) == 0
    path.write_text('{"step": 1}\nnot json\n{"step": 3}\n')
    with pytest.raises(ValueError, match=r"metrics.jsonl: line 2 is not a JSON object"):
        truncate_metrics(path, 1)
    path.write_text('{"step": "x"}\n')
    with pytest.raises(ValueError, match=r"line 1 has step 'x'"):
        truncate_metrics(path, 1)


def test_a_resume_after_a_kill_logs_each_step_once(video, tmp_path):
    first = Trainer(tiny_config(tmp_path, video, max_steps=2))
    first.train()
    metrics = tmp_path / "run" / "metrics.jsonl"
    with metrics.open("a") as fh:                                     # steps a killed run did after last.pt
        fh.write(json.dumps({"step": 3, "loss": 9.0}) + "\n" + '{"step": 4')
    Trainer(tiny_config(tmp_path, video, max_steps=4), resume="last").train()
    rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    assert [r["step"] for r in rows] == [1, 2, 3, 4] and rows[2]["loss"] != 9.0


def test_a_cuda_rng_state_of_more_devices_than_present_restores_the_current_ones(monkeypatch):
    from plnet_plugin.baseline import checkpoint

    restored = []

    def one_device(state, device="cuda"):                            # a machine with one CUDA device
        index = device if isinstance(device, int) else torch.device(device).index or 0
        if index >= 1:
            raise IndexError(f"no CUDA device {index}")
        restored.append((index, state.clone()))

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    monkeypatch.setattr(torch.cuda, "current_device", lambda: 0)
    monkeypatch.setattr(torch.cuda, "set_rng_state", one_device)
    monkeypatch.setattr(torch.cuda.random, "set_rng_state", one_device)
    state = checkpoint.rng_state()
    state["cuda"] = torch.stack([torch.full((16,), i, dtype=torch.uint8) for i in range(8)])   # written with 8 GPUs
    checkpoint.set_rng_state(state)
    assert [(i, int(s[0])) for i, s in restored] == [(0, 0)]
    restored.clear()
    state["cuda"] = torch.full((1, 16), 5, dtype=torch.uint8)          # the one row of the writer's device
    checkpoint.set_rng_state(state)
    assert [(i, int(s[0])) for i, s in restored] == [(0, 5)]
