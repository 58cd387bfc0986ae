"""``plnet train`` loses no work: a finished run survives a rerun, SIGINT / SIGTERM and an unreadable
image save ``last.pt`` at the last completed step, old checkpoints can be pruned, and the first
render of the default data says what it does."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_cli_errors import run
from tiny_run import HEIGHT, WIDTH, write_tiny_video

from plnet_plugin.baseline.checkpoint import load_checkpoint
from plnet_plugin.baseline.hookspec import hookimpl

#: the run folder name under which :func:`plnet_log` below corrupts the training images
CORRUPTING_RUN = "corrupt_after_step_3"


@hookimpl
def plnet_log(step, scalars, images, config):
    """Plugin side of the data-error test (``--plugin test_train_safety``): after step 3 every
    training image of the run named :data:`CORRUPTING_RUN` becomes unreadable on disk."""
    if Path(config.out).name == CORRUPTING_RUN and step == 3:
        for path in Path(config.data).rglob("rgb/*.png"):
            path.write_bytes(b"not a png any more")


def common(data: Path, run: Path) -> list[str]:
    return ["--data", str(data), "--height", str(HEIGHT), "--width", str(WIDTH), "--frame-step", "1",
            "--batch-size", "2", "--method", "baseline", "--device", "cpu", "--no-progress", "--log-every", "1",
            "--out", str(run)]


def test_a_finished_run_survives_a_rerun_and_overwrite_starts_afresh(tmp_path, capsys):
    data, out = write_tiny_video(tmp_path / "video"), tmp_path / "run"
    status, err = run(["train", *common(data, out), "--steps", "2", "--save-every", "1"], capsys)
    assert status == 0, err
    assert "training baseline on synthetic" in err and "2 steps" in err and str(out / "checkpoints") in err
    before = {p.relative_to(out): p.stat().st_mtime_ns for p in sorted(out.rglob("*")) if p.is_file()}
    assert sorted(str(p) for p in before if "step_" in str(p)) == ["checkpoints/step_0000001.pt"]
    status, err = run(["train", *common(data, out), "--steps", "5"], capsys)
    assert status == 2 and "Traceback" not in err
    (line,) = err.strip().splitlines()
    assert line.startswith("plnet train: error: --out") and "already holds a run (last logged step 2)" in line
    assert "--resume" in line and "--overwrite" in line
    assert {p.relative_to(out): p.stat().st_mtime_ns for p in sorted(out.rglob("*")) if p.is_file()} == before
    status, err = run(["train", *common(data, out), "--steps", "1", "--overwrite"], capsys)
    assert status == 0, err
    assert load_checkpoint(out / "checkpoints" / "last.pt")["step"] == 1
    assert [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()] == [1]
    assert not list((out / "checkpoints").glob("step_*.pt"))  # the old run's checkpoints went first
    status, err = run(["train", *common(data, out), "--steps", "2", "--resume", "--overwrite"], capsys)
    assert status == 2 and "give one of them" in err


def test_out_that_is_a_file_and_a_missing_resume_fail_before_anything_is_built(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    data = tmp_path / "no_data_needed"
    status, err = run(["train", *common(data, tmp_path / "file")], capsys)
    assert status == 2 and "is a file, expected a run folder" in err and "Traceback" not in err
    status, err = run(["train", *common(data, tmp_path / "new"), "--resume"], capsys)
    assert status == 2 and "to resume from not found" in err
    assert not (tmp_path / "new").exists()


def test_keep_checkpoints_prunes_the_oldest_step_files(tmp_path, capsys):
    data, out = write_tiny_video(tmp_path / "video"), tmp_path / "run"
    status, err = run(["train", *common(data, out), "--steps", "3", "--save-every", "1", "--keep-checkpoints", "1"],
                      capsys)
    assert status == 0, err
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["last.pt", "step_0000002.pt"]
    assert load_checkpoint(out / "checkpoints" / "step_0000002.pt")["step"] == 2


def test_a_data_error_mid_run_saves_first_and_names_the_file(tmp_path, capsys):
    data, out = write_tiny_video(tmp_path / "video"), tmp_path / CORRUPTING_RUN
    status, err = run(["train", *common(data, out), "--steps", "20", "--save-every", "100",
                       "--plugin", "test_train_safety"], capsys)
    assert status == 2 and "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith("plnet train: error: could not load the batch of step 4: cannot read image")
    assert ".png': not a decodable PNG/JPEG file; checkpoint saved at step 3;" in line and "--resume" in line
    assert load_checkpoint(out / "checkpoints" / "last.pt")["step"] == 3


def start_training(args: list[str]) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "plnet_plugin", "train", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def wait_for_steps(child: subprocess.Popen, metrics: Path, steps: int, seconds: float = 600) -> None:
    """Wait until ``metrics`` logs ``steps`` steps; fail if the run ends or ``seconds`` pass first."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if metrics.is_file() and len(metrics.read_text().splitlines()) >= steps:
            return
        assert child.poll() is None, child.stdout.read()
        time.sleep(0.05)
    raise AssertionError("the run did not reach its steps in time")


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_saves_last_pt_at_the_current_step_and_resume_continues(tmp_path, signum):
    data, out = write_tiny_video(tmp_path / "video"), tmp_path / "run"
    child = start_training([*common(data, out), "--steps", "500", "--save-every", "1000"])
    wait_for_steps(child, out / "metrics.jsonl", 3)
    child.send_signal(signum)
    output, _ = child.communicate(timeout=120)
    assert child.returncode == 128 + signum, output
    assert "Traceback" not in output
    step = load_checkpoint(out / "checkpoints" / "last.pt")["step"]
    logged = [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert step >= 3 and logged[-1] == step  # every completed step is in last.pt (no step_*.pt: save-every 1000)
    assert output.strip().splitlines()[-1] == f"plnet train: interrupted at step {step}; checkpoint saved; continue with --resume"
    resumed = start_training([*common(data, out), "--steps", str(step + 2), "--resume"])
    output, _ = resumed.communicate(timeout=120)
    assert resumed.returncode == 0 and f"done: step {step + 2}" in output, output


def test_first_use_render_says_what_where_and_how_many(tmp_path, monkeypatch, capsys):
    from plnet_plugin.baseline import dataset
    from plnet_plugin.baseline.config import TrainConfig

    monkeypatch.setattr(dataset, "DEFAULT_SYNTHETIC", {"scenes": 2, "frames": 3, "camera": "walk"})
    config = TrainConfig(height=32, width=32, progress=False)
    dataset.render_default_set(tmp_path / "cache", config)
    err = capsys.readouterr().err
    assert "rendering the synthetic training set once: 2 of 2 scenes x 3 frames at 32x32 (6 frames to render)" in err
    assert str(tmp_path / "cache") in err and "PLNET_CACHE" in err
    assert sorted(p.name for p in (tmp_path / "cache" / "train").iterdir()) == ["scene_0000", "scene_0001"]
    dataset.render_default_set(tmp_path / "cache", config)
    assert capsys.readouterr().err == ""  # complete: nothing to say, nothing rendered
