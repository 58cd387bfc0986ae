"""The files the product reads back, when they are empty, cut short, of the wrong type or with the
wrong keys: one line naming the file and what is wrong, or recomputed where they are a cache, and a
finished run is never lost. Also the experiment runs' lock and atomic ``done.json``."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from test_cli_errors import assert_one_line_error, run

from plnet_plugin.baseline.checkpoint import write_text_atomically
from plnet_plugin.experiments import ablation, runs
from plnet_plugin.experiments.budget import AblationBudget

BAD_JSON = {"empty": "", "truncated": '{"method": "plnet", "lr"', "wrong type": "[1, 2]",
            "wrong keys": '{"method": "plnet", "bogus": 1}', "wrong value type": '{"lr": "fast"}'}


@pytest.mark.parametrize("case", list(BAD_JSON))
def test_a_bad_done_json_is_one_line_naming_it_and_the_finished_run_stays(case, tmp_path, monkeypatch):
    monkeypatch.setattr("plnet_plugin.baseline.trainer.Trainer", None)      # nothing may be trained
    config = ablation.row_config("l", 0, AblationBudget(steps=7), tmp_path, tmp_path / "l", progress=False)
    folder = tmp_path / "l"
    folder.mkdir()
    (folder / "model.pt").write_bytes(b"weights")
    (folder / "done.json").write_text(BAD_JSON[case])
    with pytest.raises(ValueError, match=rf"{folder / 'done.json'}.*delete {folder} to train that run afresh") as info:
        runs.train_run(config)
    assert "\n" not in str(info.value)
    assert (folder / "model.pt").read_bytes() == b"weights" and (folder / "done.json").read_text() == BAD_JSON[case]


def test_a_bad_done_json_beside_readable_weights_is_written_again_from_them(tmp_path, monkeypatch, capsys):
    from plnet_plugin.baseline.checkpoint import save_checkpoint

    monkeypatch.setattr("plnet_plugin.baseline.trainer.Trainer", None)
    config = ablation.row_config("l", 0, AblationBudget(steps=7), tmp_path, tmp_path / "l", progress=False)
    weights = save_checkpoint({"step": 7, "config": config.to_dict(), "model": {}}, tmp_path / "l" / "model.pt")
    for text in BAD_JSON.values():
        (tmp_path / "l" / "done.json").write_text(text)
        assert runs.train_run(config) == weights                         # reused, not retrained
        assert runs.read_done(tmp_path / "l" / "done.json") == runs.run_identity(config)
    assert "written again from the config in" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["truncated", "wrong type", "wrong keys"])
def test_a_bad_config_yaml_of_an_interrupted_run_is_one_line_and_keeps_its_checkpoint(case, tmp_path, monkeypatch):
    monkeypatch.setattr("plnet_plugin.baseline.trainer.Trainer", None)
    config = ablation.row_config("l", 0, AblationBudget(steps=7), tmp_path, tmp_path / "l", progress=False)
    last = tmp_path / "l" / "checkpoints" / "last.pt"
    last.parent.mkdir(parents=True)
    last.write_bytes(b"checkpoint")
    text = {"truncated": "method: [plnet", "wrong type": "- 1\n", "wrong keys": "bogus: 1\n"}[case]
    (tmp_path / "l" / "config.yaml").write_text(text)
    with pytest.raises(ValueError, match=rf"config file '{tmp_path / 'l' / 'config.yaml'}'"):
        runs.train_run(config)
    assert last.read_bytes() == b"checkpoint"


def test_done_json_is_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "done.json"
    write_text_atomically(path, '{"old": 1}\n')

    def fail(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_text_atomically(path, '{"new": 2}\n')
    assert path.read_text() == '{"old": 1}\n' and [p.name for p in tmp_path.iterdir()] == ["done.json"]


def test_processes_sharing_work_render_the_data_one_at_a_time(tmp_path, monkeypatch):
    import fcntl

    rendered = []
    monkeypatch.setattr("plnet_plugin.data.synthetic.writer.write_synthetic_dataset",
                        lambda root, split, **kwargs: rendered.append(split))
    root = tmp_path / "data"
    root.mkdir()
    with open(root / ".lock", "a") as held:                       # another process is rendering
        fcntl.flock(held, fcntl.LOCK_EX)
        worker = threading.Thread(target=runs.prepare_data, args=(root, AblationBudget(), False))
        worker.start()
        time.sleep(0.5)
        assert worker.is_alive() and rendered == []
        fcntl.flock(held, fcntl.LOCK_UN)
    worker.join(timeout=10)
    assert rendered == ["train", "test"]


def test_processes_asking_for_the_same_run_train_it_once(tmp_path, monkeypatch):
    """Two processes that share WORK and ask for the same run (the start of finetune_priors.py's
    split processes): the second waits on the run folder's lock, then reuses the finished run."""
    from plnet_plugin.baseline.checkpoint import save_checkpoint, save_weights

    trained = []

    class Recorder:
        def __init__(self, config, resume=None, overwrite=False):
            self.config = config

        def train(self):
            trained.append(self.config.out)
            out = Path(self.config.out)
            save_checkpoint({"step": 7, "config": self.config.to_dict(), "model": {"depth.w": torch.ones(2)}},
                            out / "checkpoints" / "last.pt")

    monkeypatch.setattr("plnet_plugin.baseline.trainer.Trainer", Recorder)
    config = ablation.row_config("b", 0, AblationBudget(steps=7), tmp_path, tmp_path / "b", progress=False)
    with runs.folder_lock(tmp_path / "b"):                       # another process is training it
        worker = threading.Thread(target=runs.train_run, args=(config,))
        worker.start()
        time.sleep(0.5)
        assert worker.is_alive() and trained == []
        Recorder(config).train()                                  # ... and finishes it
        save_weights(tmp_path / "b" / "checkpoints" / "last.pt", tmp_path / "b" / "model.pt")
        write_text_atomically(tmp_path / "b" / "done.json", json.dumps(runs.run_identity(config)))
    worker.join(timeout=10)
    assert not worker.is_alive() and trained == [str(tmp_path / "b")]   # the holder's run only


@pytest.mark.parametrize("content", [b"", b"\x89PNG\r\n\x1a\n\x00\x00", b"not a png"])
def test_a_bad_cached_label_map_is_recomputed(content, tmp_path):
    from plnet_plugin.priors.cache import cache_or_compute

    image = np.zeros((64, 96, 3), np.uint8)
    image[:, 48:] = 200
    seg, line = tmp_path / "a_seg.png", tmp_path / "a_line.png"
    first = cache_or_compute(seg, line, image, write=True)
    seg.write_bytes(content)
    again = cache_or_compute(seg, line, image, write=True)
    assert not again.from_cache and np.array_equal(again.plane, first.plane)
    assert cache_or_compute(seg, line, None).from_cache                 # rewritten
    import cv2

    cv2.imwrite(str(seg), np.zeros((64, 96, 3), np.uint8))              # wrong type: 3 channels
    assert not cache_or_compute(seg, line, image).from_cache
    cv2.imwrite(str(seg), np.zeros((32, 96), np.uint16))                # wrong shape
    assert not cache_or_compute(seg, line, image).from_cache


def test_a_broken_train_config_is_one_line(tmp_path, capsys):
    for text, needle in (("foo: [1", "is not valid YAML: expected ',' or ']'"),
                         ("- 1\n", "must hold a mapping, got list"),
                         ("bogus: 1\n", "unknown config keys ['bogus']"),
                         ("lr: fast\n", "lr must be float, got 'fast'"),
                         ("scales: 0\n", "scales must be a list of int, got 0")):
        (tmp_path / "bad.yaml").write_text(text)
        status, err = run(["train", "--config", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "run")], capsys)
        assert_one_line_error(status, err, "train", str(tmp_path / "bad.yaml"), needle)
        assert not (tmp_path / "run").exists()
    (tmp_path / "bad.json").write_text('{"lr": 1')
    status, err = run(["train", "--config", str(tmp_path / "bad.json")], capsys)
    assert_one_line_error(status, err, "train", "is not valid JSON")


def test_a_checkpoint_config_of_the_wrong_type_is_refused_on_resume(tmp_path, capsys):
    from plnet_plugin.baseline.checkpoint import save_checkpoint

    save_checkpoint({"step": 1, "config": [1, 2]}, tmp_path / "run" / "checkpoints" / "last.pt")
    status, err = run(["train", "--out", str(tmp_path / "run"), "--resume"], capsys)
    assert_one_line_error(status, err, "train", "has an invalid config")
    assert torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=True)["step"] == 1


@pytest.mark.parametrize(("text", "needle"), [("", "got 0 numbers"), ("100 100 31.5", "got 3 numbers"),
                                               ("fx 100 31.5 31.5", "expected numbers, got 'fx'")])
def test_a_bad_intrinsics_file_names_itself(text, needle, tmp_path):
    from plnet_plugin.data.sequence import read_intrinsics

    (tmp_path / "intrinsics.txt").write_text(text)
    with pytest.raises(ValueError, match=rf"intrinsics file {tmp_path / 'intrinsics.txt'}.*{needle}"):
        read_intrinsics(tmp_path / "intrinsics.txt")


@pytest.mark.parametrize(("text", "needle"), [("", "got lengths"), ("1 0 0 0 0 1 0 0 0 0 1\n", "got lengths"),
                                               ("1 0 0 0 0 1 0 0 0 0 1 x\n", "expected numbers, got 'x'")])
def test_a_bad_poses_file_names_itself(text, needle, tmp_path):
    from plnet_plugin.data.sequence import read_poses

    (tmp_path / "poses.txt").write_text(text)
    with pytest.raises(ValueError, match=rf"poses file {tmp_path / 'poses.txt'}.*{needle}"):
        read_poses(tmp_path / "poses.txt")


@pytest.mark.parametrize(("text", "needle"), [("", "lists no targets"), ("scene_a\n", "expected 'scene frame'"),
                                               ("scene_a x\n", "expected 'scene frame'")])
def test_a_bad_split_file_names_itself(text, needle, tmp_path):
    from plnet_plugin.data.nyu_train import read_split_file

    (tmp_path / "train.txt").write_text(text)
    with pytest.raises(ValueError, match=rf"split file {tmp_path / 'train.txt'}.*{needle}"):
        read_split_file(tmp_path / "train.txt")


@pytest.mark.parametrize("text", ["", '{"segments": [{"p2d": [1, 2]', "[1, 2]", '{"lines": []}',
                                  '{"segments": [{"p2d": "x"}]}'])
def test_a_bad_line_file_names_itself(text, tmp_path):
    from plnet_plugin.data.sequence import SyntheticIndoor

    (tmp_path / "lines.json").write_text(text)
    with pytest.raises(ValueError, match=rf"line file {tmp_path / 'lines.json'} must hold"):
        SyntheticIndoor._read_lines((tmp_path / "lines.json",), 0, None)


@pytest.mark.parametrize("text", ["", '{"source": "/da', "[1]", '{"src": "/data"}', '{"source": 3}'])
def test_a_bad_prior_cache_manifest_names_itself(text, tmp_path):
    from plnet_plugin.priors.layout import MirroredCache

    (tmp_path / "priors.json").write_text(text)
    with pytest.raises(ValueError, match=rf"{tmp_path / 'priors.json'}"):
        MirroredCache.open(tmp_path)


def test_a_config_file_takes_yaml_exponents_and_lists_as_numbers(tmp_path):
    from plnet_plugin.baseline.config import TrainConfig

    (tmp_path / "run.yaml").write_text("lr: 3e-4\nw_pc: 2\nscales: [0, 1]\n")    # YAML reads 3e-4 as a string
    config = TrainConfig.from_file(tmp_path / "run.yaml")
    assert (config.lr, config.w_pc, config.scales) == (3e-4, 2.0, [0, 1]) and isinstance(config.w_pc, float)
