"""Prior cache: path layout, 16-bit PNG round trip, atomic writes, load-or-compute, ``plnet priors``."""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import pytest
from plnet_plugin.experiments.room_images import room_image

from plnet_plugin.cli import main as plnet
from plnet_plugin.images import ImageReadError
from plnet_plugin.priors import cache
from plnet_plugin.priors.cache import (
    compute_priors,
    find_images,
    load_or_compute_priors,
    prior_cache_paths,
    read_label_png,
    write_label_png,
)


def test_cache_paths_follow_the_dataset_layout(tmp_path):
    seg, line = prior_cache_paths(tmp_path / "scene" / "rgb" / "000123.png")
    assert seg == tmp_path / "scene" / "priors" / "000123_seg.png"
    assert line == tmp_path / "scene" / "priors" / "000123_line.png"
    seg, line = prior_cache_paths(tmp_path / "photos" / "img.jpg")
    assert (seg, line) == (tmp_path / "photos" / "priors" / "img_seg.png", tmp_path / "photos" / "priors" / "img_line.png")
    seg, _ = prior_cache_paths(tmp_path / "src" / "a" / "rgb" / "1.png", tmp_path / "src", tmp_path / "out")
    assert seg == tmp_path / "out" / "a" / "priors" / "1_seg.png"
    with pytest.raises(ValueError, match="not under src_root"):
        prior_cache_paths(tmp_path / "elsewhere" / "1.png", tmp_path / "src", tmp_path / "out")
    with pytest.raises(ValueError, match="together"):
        prior_cache_paths("x.png", src_root="a")


def test_sixteen_bit_labels_round_trip_without_leftovers(tmp_path):
    labels = np.arange(30 * 40, dtype=np.int64).reshape(30, 40) * 50  # up to 59950 > 255
    labels[0, 0] = 65535
    path = tmp_path / "deep" / "folder" / "x_seg.png"
    write_label_png(path, labels)
    back = read_label_png(path)
    assert back.dtype == np.int32
    np.testing.assert_array_equal(back, labels)
    assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED).dtype == np.uint16
    assert sorted(p.name for p in path.parent.iterdir()) == ["x_seg.png"]  # no temp file left
    write_label_png(path, np.zeros((2, 3), np.int32))  # replaces the old file
    assert read_label_png(path).shape == (2, 3)


def test_failed_write_leaves_the_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "x_seg.png"
    write_label_png(path, np.full((4, 4), 7, np.int32))

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(cache.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_label_png(path, np.zeros((4, 4), np.int32))
    monkeypatch.undo()
    assert (read_label_png(path) == 7).all()
    assert [p.name for p in tmp_path.iterdir()] == ["x_seg.png"]


@pytest.mark.parametrize(
    "labels, match",
    [(np.array([[70000]]), r"\[0, 65535\]"), (np.array([[-1]]), r"\[0, 65535\]"),
     (np.zeros((2, 2), np.float32), "integer"), (np.zeros((2, 2, 2), np.int32), r"\(H, W\)")],
)
def test_write_rejects_bad_labels(tmp_path, labels, match):
    with pytest.raises(ValueError, match=f"labels.*{match}"):
        write_label_png(tmp_path / "x.png", labels)


def test_read_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.png"):
        read_label_png(tmp_path / "missing.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="bad.png"):
        read_label_png(bad)
    colour = tmp_path / "colour.png"
    cv2.imwrite(str(colour), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="colour.png.*one-channel"):
        read_label_png(colour)
    with pytest.raises(ImageReadError, match="bad.png"):
        cache.read_rgb(bad)


def test_compute_priors_equals_the_extractors_and_rejects_unknown_parameters():
    rgb, _, _ = room_image(1)
    plane, line = compute_priors(rgb, k=200.0, distance=1.5)
    import plnet_plugin as pp

    np.testing.assert_array_equal(plane, pp.extract_superpixels(rgb, k=200.0))
    np.testing.assert_array_equal(line, pp.extract_lines(rgb, distance=1.5)[0])
    with pytest.raises(ValueError, match="unknown prior parameter.*'scale'"):
        compute_priors(rgb, scale=1.0)


def _write_rgb(path: Path, seed: int) -> np.ndarray:
    rgb = room_image(seed, height=96, width=128)[0]
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return rgb


def test_load_or_compute_uses_a_valid_cache_and_recomputes_a_stale_one(tmp_path):
    image = tmp_path / "scene" / "rgb" / "000000.png"
    rgb = _write_rgb(image, 0)
    seg, line = prior_cache_paths(image)
    plane, lines = load_or_compute_priors(image)
    assert not seg.exists()  # write=False
    np.testing.assert_array_equal(plane, compute_priors(rgb)[0])
    load_or_compute_priors(image, write=True)
    np.testing.assert_array_equal(read_label_png(seg), plane)
    np.testing.assert_array_equal(read_label_png(line), lines)
    # a valid cache is what gets returned (here doctored to a known map)
    write_label_png(seg, np.full(rgb.shape[:2], 300, np.int32))
    assert (load_or_compute_priors(image)[0] == 300).all()
    assert (load_or_compute_priors(image, rgb_uint8=rgb)[0] == 300).all()
    # a cache of another resolution than the given pixels is stale: recomputed (and rewritten)
    small = cv2.resize(rgb, (64, 48), interpolation=cv2.INTER_AREA)
    plane_small, _ = load_or_compute_priors(image, rgb_uint8=small, write=True)
    assert plane_small.shape == (48, 64) and read_label_png(seg).shape == (48, 64)
    # an unreadable cache file is ignored
    seg.write_bytes(b"half a png")
    np.testing.assert_array_equal(load_or_compute_priors(image)[0], plane)


def _dataset(root: Path) -> list[Path]:
    images = [root / "s1" / "rgb" / f"{i:06d}.png" for i in range(3)] + [root / "s2" / "rgb" / "000000.jpg"]
    for seed, path in enumerate(images):
        _write_rgb(path, seed)
    depth = root / "s1" / "depth" / "000000.png"
    depth.parent.mkdir()
    cv2.imwrite(str(depth), np.full((96, 128), 1500, np.uint16))
    return images


def test_find_images_takes_rgb_folders_and_skips_priors(tmp_path):
    images = _dataset(tmp_path)
    (tmp_path / "s1" / "priors").mkdir()
    cv2.imwrite(str(tmp_path / "s1" / "priors" / "000000_seg.png"), np.zeros((4, 4), np.uint16))
    assert find_images(tmp_path) == sorted(images)
    flat = tmp_path / "flat"
    _write_rgb(flat / "a.png", 0)
    _write_rgb(flat / "sub" / "B.JPG", 1)
    assert find_images(flat) == [flat / "a.png", flat / "sub" / "B.JPG"]
    with pytest.raises(ValueError, match="src_dir"):
        find_images(tmp_path / "nothing")


def test_cli_writes_the_cache_and_resumes(tmp_path, caplog):
    images = _dataset(tmp_path)
    caplog.set_level(logging.INFO, logger="plnet_plugin.priors.priors_cli")
    assert plnet(["priors", str(tmp_path), "--workers", "1"]) == 0
    assert "4 written, 0 already cached" in caplog.text
    for image in images:
        seg, line = prior_cache_paths(image)
        rgb = cv2.cvtColor(cv2.imread(str(image)), cv2.COLOR_BGR2RGB)
        expected = compute_priors(rgb)
        np.testing.assert_array_equal(read_label_png(seg), expected[0])
        np.testing.assert_array_equal(read_label_png(line), expected[1])
    assert not (tmp_path / "s1" / "depth" / "priors").exists()
    # second run: everything cached; a broken cache file is redone
    first = prior_cache_paths(images[0])[0]
    first.write_bytes(b"truncated")
    caplog.clear()
    assert plnet(["priors", str(tmp_path), "--workers", "1"]) == 0
    assert "1 written, 3 already cached" in caplog.text
    caplog.clear()
    assert plnet(["priors", str(tmp_path), "--workers", "1", "--overwrite"]) == 0
    assert "4 written, 0 already cached" in caplog.text


@pytest.mark.slow
def test_cli_process_pool_bad_image_and_out_folder(tmp_path, caplog, capsys):
    src, out = tmp_path / "src", tmp_path / "out"
    images = _dataset(src)
    corrupt = src / "s2" / "rgb" / "000001.png"
    corrupt.write_bytes(b"this is not a png")
    caplog.set_level(logging.INFO, logger="plnet_plugin.priors.priors_cli")
    assert plnet(["priors", str(src), "--out", str(out), "--workers", "2"]) == 2
    error = capsys.readouterr().err
    assert error.startswith("plnet priors: error: ") and "000001.png" in error and "--skip-bad" in error
    caplog.clear()
    assert plnet(["priors", str(src), "--out", str(out), "--workers", "2", "--skip-bad"]) == 0
    assert "skipping" in caplog.text and str(corrupt) in caplog.text and "1 unreadable skipped" in caplog.text
    for image in images:
        seg, line = prior_cache_paths(image, src, out)
        assert seg.is_relative_to(out) and read_label_png(seg).shape == read_label_png(line).shape == (96, 128)
    assert not list(src.rglob("priors"))
    assert not list(out.rglob("*.tmp"))


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    _write_rgb(tmp_path / "a.png", 0)
    with pytest.raises(SystemExit) as exit_info:
        plnet(["priors", str(tmp_path), "--workers", "0"])
    assert exit_info.value.code == 2
    assert "argument --workers: must be >= 1, got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        plnet(["priors", str(tmp_path / "missing")])
    assert "missing' does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert plnet(["priors", str(tmp_path / "empty")]) == 2
    assert "holds no .png/.jpg/.jpeg images" in capsys.readouterr().err
    assert not (tmp_path / "priors").exists()


@pytest.mark.parametrize("name", ["plnet_plugin.priors.superpixels", "plnet_plugin.priors.lines", "plnet_plugin.priors.cache"])
def test_docstring_examples_run(name):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
