"""Every command: bad input is one line ``plnet X: error: ...`` with exit status 2 and no traceback,
nothing is created before the inputs are checked, and every flag's help shows its default."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
from test_eval_cli import checkpoint, write_nyu2_test  # noqa: F401  (checkpoint: a fixture)

from plnet_plugin import cli


def run(argv: list[str], capsys) -> tuple[int, str]:
    """``plnet argv`` in this process: (exit status, stderr). An exception escaping is a traceback."""
    try:
        status = cli.main(argv)
    except SystemExit as exc:
        status = exc.code
    return status, capsys.readouterr().err


def assert_one_line_error(status: int, err: str, command: str, *needles: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2, err
    assert lines and lines[-1].startswith(f"plnet {command}: error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[-1], (needle, err)


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_flag_has_help_and_shows_its_default(name):
    parser = cli.command_parser(name)
    formatter = parser._get_formatter()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        flag = action.option_strings[0] if action.option_strings else action.dest
        assert action.help and action.help != argparse.SUPPRESS, f"plnet {name} {flag} has no help"
        if action.option_strings and not action.required and action.nargs != 0:
            if isinstance(action, argparse.BooleanOptionalAction) and action.default is not argparse.SUPPRESS:
                continue  # argparse appends the default of --x/--no-x itself
            assert "default" in formatter._get_help_string(action), f"plnet {name} {flag} does not show its default"


def test_help_of_train_shows_the_presets_and_the_step_alias(capsys):
    with pytest.raises(SystemExit):
        cli.main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--steps STEPS, --max-steps STEPS" in text
    assert "(default: from --method: baseline disparity, plnet planar)" in text
    assert "(default: 500)" in text and "(default: from --dataset: nyu 12, folder 12, synthetic 4)" in text


def _images(folder, names=("a.png", "b.png")):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for name in names:
        cv2.imwrite(str(folder / name), rng.integers(0, 256, (20, 30, 3), dtype=np.uint8))
    return folder


@pytest.fixture
def files(tmp_path):
    """A folder of good images, one with a corrupt image, an empty folder, a non-image, a plain file,
    a garbage checkpoint."""
    good = _images(tmp_path / "good")
    bad = _images(tmp_path / "bad")
    (bad / "c.png").write_bytes(b"not a png at all")
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes.txt").write_text("not an image\n")
    (tmp_path / "garbage.pt").write_bytes(b"\x00garbage")
    return {"good": good, "bad": bad, "empty": tmp_path / "empty", "text": tmp_path / "notes.txt",
            "file": tmp_path / "notes.txt", "garbage": tmp_path / "garbage.pt", "out": tmp_path / "out"}


PREDICT_CASES = {
    "missing input": (["{missing}"], "does not exist"),
    "empty folder": (["{empty}"], "holds no .png/.jpg/.jpeg images"),
    "corrupt image": (["{bad}"], "c.png"),
    "non-image file": (["{text}"], "notes.txt"),
    "garbage checkpoint": (["{good}", "--checkpoint", "{garbage}"], "corrupt or not a plnet_plugin checkpoint"),
    "checkpoint is a folder": (["{good}", "--checkpoint", "{empty}"], "is a folder, expected a file"),
    "negative scale": (["{good}", "--scale", "-1"], "argument --scale: must be > 0, got -1"),
    "three intrinsics": (["{good}", "--intrinsics", "1", "2", "3"], "--intrinsics takes 'fx fy cx cy'"),
    "zero focal length": (["{good}", "--intrinsics", "0", "1", "2", "3"], "fx and fy must be positive"),
    "out is a file": (["{good}", "--out", "{file}"], "argument --out:"),
    "unknown device": (["{good}", "--device", "tpu"], "argument --device:"),
}


@pytest.mark.parametrize("case", sorted(PREDICT_CASES))
def test_predict_bad_input_is_one_line_and_writes_nothing(case, files, checkpoint, capsys):  # noqa: F811
    argv, needle = PREDICT_CASES[case]
    values = {**files, "missing": files["out"].parent / "missing"}
    args = [a.format(**values) for a in argv]
    if "--checkpoint" not in args:
        args += ["--checkpoint", str(checkpoint)]
    if "--out" not in args:
        args += ["--out", str(files["out"])]
    status, err = run(["predict", *args, "--device", "cpu"] if "--device" not in args else ["predict", *args], capsys)
    assert_one_line_error(status, err, "predict", needle)
    assert not files["out"].exists()


def test_predict_skip_bad_writes_the_good_images(files, checkpoint, capsys):  # noqa: F811
    out = files["out"]
    argv = ["predict", str(files["bad"]), "--checkpoint", str(checkpoint), "--out", str(out), "--no-ply",
            "--device", "cpu", "--skip-bad"]
    assert cli.main(argv) == 0
    assert "skipping: cannot read image" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["a_depth.png", "a_depth_color.png", "b_depth.png",
                                                     "b_depth_color.png"]


EXPORT_CASES = {
    "out is a folder": (["--out", "{empty}"], "argument --out:", "is a folder"),
    "garbage checkpoint": (["--checkpoint", "{garbage}"], "corrupt or not a plnet_plugin checkpoint"),
    "missing checkpoint": (["--checkpoint", "{missing}"], "argument --checkpoint:", "does not exist"),
    "unknown format": (["--format", "tflite"], "argument --format: invalid choice"),
}


@pytest.mark.parametrize("case", sorted(EXPORT_CASES))
def test_export_bad_input_is_one_line(case, files, checkpoint, capsys):  # noqa: F811
    argv, *needles = EXPORT_CASES[case]
    values = {**files, "missing": files["out"].parent / "missing.pt"}
    args = [a.format(**values) for a in argv]
    defaults = {"--checkpoint": str(checkpoint), "--format": "torchscript", "--out": str(files["out"] / "m.pt")}
    for flag, value in defaults.items():
        if flag not in args:
            args += [flag, value]
    assert_one_line_error(*run(["export", *args], capsys), "export", *needles)
    assert not files["out"].exists()


EVAL_CASES = {
    "missing data": (["--data", "{missing}"], "argument --data:", "does not exist"),
    "unknown layout": (["--data", "{empty}"], "cannot tell the dataset layout"),
    "zero max images": (["--max-images", "0"], "argument --max-images: must be >= 1, got 0"),
    "negative figures": (["--figures", "-1"], "argument --figures: must be >= 0, got -1"),
    "garbage checkpoint": (["--checkpoint", "{garbage}"], "corrupt or not a plnet_plugin checkpoint"),
    "out is a file": (["--out", "{file}"], "argument --out:", "is a file, expected a folder"),
    "corrupt test image": ([], "00001_colors.png", "--skip-bad"),
}


@pytest.mark.parametrize("case", sorted(EVAL_CASES))
def test_eval_bad_input_is_one_line(case, files, checkpoint, capsys):  # noqa: F811
    nyu = write_nyu2_test(files["out"].parent / "nyu")
    (nyu / "nyu2_test" / "00001_colors.png").write_bytes(b"truncated")
    argv, *needles = EVAL_CASES[case]
    values = {**files, "missing": files["out"].parent / "missing"}
    args = [a.format(**values) for a in argv]
    defaults = {"--checkpoint": str(checkpoint), "--data": str(nyu), "--out": str(files["out"])}
    for flag, value in defaults.items():
        if flag not in args:
            args += [flag, value]
    assert_one_line_error(*run(["eval", *args, "--no-progress", "--device", "cpu"], capsys), "eval", *needles)


def test_eval_skip_bad_scores_the_readable_images(files, checkpoint, capsys):  # noqa: F811
    import json

    nyu = write_nyu2_test(files["out"].parent / "nyu")
    (nyu / "nyu2_test" / "00001_colors.png").write_bytes(b"truncated")
    argv = ["eval", "--checkpoint", str(checkpoint), "--data", str(nyu), "--out", str(files["out"]), "--skip-bad",
            "--no-structure", "--figures", "0", "--no-progress", "--device", "cpu"]
    with pytest.warns(RuntimeWarning, match="skipping: cannot read image .*00001_colors.png"):
        assert cli.main(argv) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("1 images (1 unreadable skipped), protocol nyu:")
    summary = json.loads((files["out"] / "metrics.json").read_text())
    assert summary["num_images"] == 1 and len(summary["skipped"]) == 1


@pytest.mark.parametrize("command, argv, needle", [
    ("demo", ["--out", "{file}"], "argument --out:"),
    ("demo", ["--steps", "0"], "argument --steps: must be >= 1, got 0"),
    ("demo", ["--lr", "-1"], "argument --lr: must be > 0"),
    ("demo", ["--height", "100"], "height must be a positive multiple of 32, got 100"),
    ("ablate", ["--work", "{file}"], "argument --work:"),
    ("ablate", ["--test-images", "0"], "argument --test-images: must be >= 1"),
    ("ablate", ["--pose-refine", "-1"], "pose_refine must be >= 0, got -1"),
    ("ablate", ["--pose-translation-scale", "0"], "pose_translation_scale must be > 0"),
    ("train", ["--out", "{file}", "--data", "{empty}"], "is a file, expected a run folder"),
    ("train", ["--steps", "-1"], "max_steps must be >= 0"),
    ("train", ["--config", "{missing}"], "not found"),
    ("train", ["--config", "{empty}"], "is a folder, expected a .yaml or .json file"),
    ("train", ["--resume", "{empty}", "--data", "{empty}"], "is a folder, expected a checkpoint file"),
])
def test_demo_ablate_and_train_bad_input_is_one_line(command, argv, needle, files, capsys):
    values = {**files, "missing": files["out"].parent / "missing.yaml"}
    args = [a.format(**values) for a in argv]
    assert_one_line_error(*run([command, *args, "--device", "cpu"], capsys), command, needle)
    assert not files["out"].exists()


@pytest.mark.parametrize("argv, needle", [
    (["--frames", "-3"], "argument --frames: must be >= 1, got -3"),
    (["--scenes", "0"], "argument --scenes: must be >= 1, got 0"),
    (["--height", "x"], "argument --height: expected an integer, got 'x'"),
    (["--noise", "-0.1"], "argument --noise: must be >= 0"),
    (["--supersample", "2"], "argument --supersample: must be odd"),
    (["--workers", "0"], "argument --workers: must be >= 1"),
])
def test_synth_bad_flag_values(argv, needle, tmp_path, capsys):
    assert_one_line_error(*run(["synth", "--out", str(tmp_path / "s"), *argv], capsys), "synth", needle)
    assert not (tmp_path / "s").exists()


def test_synth_out_is_a_file(files, capsys):
    assert_one_line_error(*run(["synth", "--out", str(files["file"])], capsys), "synth", "is a file, expected a folder")


def test_priors_of_an_empty_folder_fails(files, capsys):
    assert_one_line_error(*run(["priors", str(files["empty"])], capsys), "priors", "holds no")


def test_debug_variable_shows_the_traceback(files):
    argv = [sys.executable, "-m", "plnet_plugin", "priors", str(files["empty"])]
    quiet = subprocess.run(argv, capture_output=True, text=True, timeout=120, env={**os.environ, "PLNET_DEBUG": ""})
    assert quiet.returncode == 2 and "Traceback" not in quiet.stderr
    assert quiet.stderr.strip().splitlines()[-1].startswith("plnet priors: error: SRC_DIR")
    loud = subprocess.run(argv, capture_output=True, text=True, timeout=120, env={**os.environ, "PLNET_DEBUG": "1"})
    assert loud.returncode == 1 and "Traceback (most recent call last)" in loud.stderr and "ValueError" in loud.stderr


def test_checkpoint_errors_keep_torchs_reason_whole_and_never_advise_weights_only_false(tmp_path):
    import torch

    from plnet_plugin.baseline.checkpoint import CheckpointError, load_checkpoint

    torch.save({"config": argparse.Namespace(a=1)}, tmp_path / "objects.pt")
    whole = (tmp_path / "objects.pt").read_bytes()
    (tmp_path / "truncated.pt").write_bytes(whole[: len(whole) // 2])
    (tmp_path / "empty.pt").write_bytes(b"")
    reasons = {}
    for name in ("objects", "truncated", "empty"):
        with pytest.raises(CheckpointError) as info:
            load_checkpoint(tmp_path / f"{name}.pt")
        reasons[name] = str(info.value)
        assert "\n" not in reasons[name] and "weights_only=False" not in reasons[name]
        assert "set to `False`" not in reasons[name] and reasons[name].endswith(")")
    assert "Unsupported global: GLOBAL argparse.Namespace was not an allowed global by default.)" in reasons["objects"]
    assert "failed finding central directory." in reasons["truncated"]
    assert "empty or truncated" in reasons["empty"]
