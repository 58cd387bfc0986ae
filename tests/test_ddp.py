"""DDP with 2 CPU processes (gloo) through torchrun: sharded data, rank-0 logs and checkpoints, SIGTERM."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from tiny_run import HEIGHT, WIDTH, write_tiny_video

from plnet_plugin.baseline.checkpoint import load_checkpoint
from plnet_plugin.baseline.hookspec import hookimpl


@hookimpl
def plnet_on_batch(batch, config, generator):
    """Plugin side of the test (``--plugin test_ddp``): each rank records the samples it trains on."""
    path = Path(config.out) / f"indices_rank{os.environ['RANK']}.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)  # rank 1 may get here before rank 0 made the run folder
    with open(path, "a") as fh:
        fh.write(json.dumps(batch["index"].tolist()) + "\n")


@pytest.mark.slow
def test_two_process_ddp_run(tmp_path):
    data = write_tiny_video(tmp_path / "video", frames=10)
    run = tmp_path / "run"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "plnet_plugin", "train", "--data", str(data), "--height", str(HEIGHT), "--width", str(WIDTH),
           "--frame-step", "1", "--batch-size", "2", "--max-steps", "3", "--method", "baseline",
           "--device", "cpu", "--no-progress", "--log-every", "1", "--out", str(run), "--plugin", "test_ddp"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, check=False)
    errors = [line for line in done.stderr.splitlines() if "Error" in line or "error" in line]
    assert done.returncode == 0, "\n".join(errors[:20]) + "\n" + done.stdout[-2000:] + done.stderr[-4000:]
    assert done.stdout.count("done: step 3") == 1  # rank 0 only
    assert load_checkpoint(run / "checkpoints" / "last.pt")["step"] == 3
    assert [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3]
    ranks = [[json.loads(line) for line in (run / f"indices_rank{r}.jsonl").read_text().splitlines()] for r in (0, 1)]
    assert len(ranks[0]) == len(ranks[1]) == 3
    # 9 targets, 5 per rank, 2 steps per epoch: within an epoch the ranks train on disjoint samples
    for step in range(2):
        assert not set(ranks[0][step]) & set(ranks[1][step])
    assert not set(ranks[0][0] + ranks[0][1]) & set(ranks[1][0] + ranks[1][1])


@pytest.mark.slow
def test_sigterm_under_ddp_saves_once_and_every_rank_exits(tmp_path):
    import signal

    from test_train_safety import wait_for_steps

    data = write_tiny_video(tmp_path / "video", frames=10)
    run = tmp_path / "run"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "plnet_plugin", "train", "--data", str(data), "--height", str(HEIGHT), "--width", str(WIDTH),
           "--frame-step", "1", "--batch-size", "2", "--steps", "500", "--save-every", "1000", "--method", "baseline",
           "--device", "cpu", "--no-progress", "--log-every", "1", "--out", str(run)]
    child = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    metrics = run / "metrics.jsonl"
    wait_for_steps(child, metrics, 3)
    child.send_signal(signal.SIGTERM)  # torchrun passes it on to both ranks
    output, _ = child.communicate(timeout=120)
    step = load_checkpoint(run / "checkpoints" / "last.pt")["step"]
    logged = [json.loads(line)["step"] for line in metrics.read_text().splitlines()]
    assert step >= 3 and logged[-1] == step, output
    assert output.count(f"plnet train: interrupted at step {step}; checkpoint saved; continue with --resume") == 1
    # both ranks left on their own (the launcher escalates to SIGKILL otherwise) and raised nothing: the
    # only traceback is the launcher's own SignalException
    assert "SIGKILL" not in output and all("plnet_plugin" not in tb for tb in output.split("Traceback")[1:]), output
    assert sorted(p.name for p in run.rglob("*") if p.is_file()) == ["config.yaml", "last.pt", "metrics.jsonl"]
