"""Write synthetic scenes in the on-disk sequence layout every reader understands.

::

    <out>/<split>/scene_0000/
        rgb/000000.png      8-bit RGB
        depth/000000.png    16-bit millimetres (z depth), 0 = invalid
        planes/000000.png   16-bit plane instance ids, 0 = not planar
        lines/000000.json   {"segments": [{"p3d": [[X,Y,Z],[X,Y,Z]], "p2d": [[u,v],[u,v]]}, ...]}
        intrinsics.txt      fx fy cx cy width height
        poses.txt           12 numbers per frame: camera-to-world [R | t], row-major
        scene.json          generator parameters; written last, marks the scene complete

Scene ``i`` of the train split uses seed ``seed + i``; the test split uses
``TEST_SEED_OFFSET + seed + i``, so the two splits never share a room.

>>> import tempfile
>>> with tempfile.TemporaryDirectory() as tmp:
...     dirs = write_synthetic_dataset(tmp, "train", scenes=1, frames=2, height=12, width=16, progress=False)
...     sorted(p.name for p in dirs[0].iterdir())
['depth', 'intrinsics.txt', 'lines', 'planes', 'poses.txt', 'rgb', 'scene.json']
"""

from __future__ import annotations

import json
import multiprocessing
import shutil
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from .render import SyntheticScene

#: test-split seeds start here, far from any train seed
TEST_SEED_OFFSET = 1_000_000
SPLITS = ("train", "test")
#: bump when the renderer changes what a seed produces (scene.json records it)
GENERATOR_VERSION = 3


def scene_seed(split: str, seed: int, index: int) -> int:
    """Seed of scene ``index`` of ``split`` for base seed ``seed``."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return seed + index + (TEST_SEED_OFFSET if split == "test" else 0)


def _write_png(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image, [cv2.IMWRITE_PNG_COMPRESSION, 3]):
        raise OSError(f"could not write {path}")


def write_frame(directory: Path, index: int, frame: dict) -> None:
    """Write one rendered frame (a :meth:`SyntheticScene.render` dict) into a scene directory."""
    name = f"{index:06d}"
    _write_png(directory / "rgb" / f"{name}.png", frame["rgb"].numpy()[..., ::-1])
    depth_mm = np.clip(np.round(frame["depth"].numpy().astype(np.float64) * 1000.0), 0, 65535).astype(np.uint16)
    _write_png(directory / "depth" / f"{name}.png", depth_mm)
    planes = frame["planes"].numpy()
    if planes.max() > 65535:
        raise ValueError(f"plane ids must fit 16 bits, got max {planes.max()}")
    _write_png(directory / "planes" / f"{name}.png", planes.astype(np.uint16))
    with open(directory / "lines" / f"{name}.json", "w") as fh:
        json.dump({"segments": frame["lines"]}, fh, separators=(",", ":"))


def write_synthetic_dataset(
    out: str | Path,
    split: str = "train",
    scenes: int = 8,
    frames: int = 200,
    height: int = 240,
    width: int = 320,
    seed: int = 0,
    progress: bool = True,
    *,
    noise_std: float = 0.0,
    supersample: int = 3,
    overwrite: bool = False,
    workers: int = 1,
) -> list[Path]:
    """Render ``scenes`` scenes of ``frames`` frames each into ``<out>/<split>/scene_XXXX``.

    Args:
        out: dataset root.
        split: ``"train"`` or ``"test"`` (disjoint seed ranges, see :func:`scene_seed`).
        scenes, frames: number of scenes and frames per scene.
        height, width: resolution in pixels.
        seed: base seed; the same arguments give byte-identical files.
        progress: show a tqdm progress bar over all frames.
        noise_std: Gaussian sensor noise on [0, 1] colours (0 keeps exact brightness constancy).
        supersample: rays per pixel along each axis, odd (default 3: the colour integrates 9 rays
            over the pixel's footprint, see :class:`SyntheticScene`); 1 casts one ray per pixel,
            whose aliased textures raise the photometric error at the true depth and pose 2.4-fold
            at 96x128 (``docs/synthetic.md``).
        overwrite: re-render scenes that are already complete with the same parameters
            (by default they are kept, so calling this on first use is cheap the second time).
        workers: scenes rendered in parallel, one single-threaded process each (the files do not
            depend on it). With 1, this process renders with one torch thread (restored after).

    Returns:
        The scene directories, in order.
    """
    for name, value in (("scenes", scenes), ("frames", frames), ("height", height), ("width", width)):
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int, got {value!r}")
    if not 0 <= seed < TEST_SEED_OFFSET - scenes:
        raise ValueError(f"seed must be in [0, {TEST_SEED_OFFSET - scenes}) to keep splits disjoint, got {seed}")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive int, got {workers!r}")
    root = Path(out) / split
    dirs = [root / f"scene_{i:04d}" for i in range(scenes)]
    jobs = []
    for i, directory in enumerate(dirs):
        meta = {"generator_version": GENERATOR_VERSION, "seed": scene_seed(split, seed, i), "frames": frames,
                "height": height, "width": width, "noise_std": noise_std,
                "supersample": supersample}
        marker = directory / "scene.json"
        if overwrite or not marker.exists() or json.loads(marker.read_text()) != meta:
            jobs.append((directory, meta))
    bar = tqdm(total=scenes * frames, initial=(scenes - len(jobs)) * frames, desc=f"synth {split}", unit="frame",
               disable=not progress)
    if workers == 1 or len(jobs) <= 1:
        # one intra-op thread: the renderer's ops are too small to gain from more, and on a shared
        # machine spinning OpenMP threads made it 20x slower; parallelism comes from ``workers``
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            for directory, meta in jobs:
                write_scene(directory, meta, bar.update)
        finally:
            torch.set_num_threads(threads)
    else:
        context = multiprocessing.get_context("spawn")
        with context.Pool(min(workers, len(jobs)), initializer=torch.set_num_threads, initargs=(1,)) as pool:
            for _ in pool.imap_unordered(_write_scene_job, jobs):
                bar.update(frames)
    bar.close()
    return dirs


def _write_scene_job(job: tuple[Path, dict]) -> None:
    write_scene(*job)


def write_scene(directory: Path, meta: dict, on_frame: Callable[[int], object] | None = None) -> None:
    """Render one scene described by ``meta`` (seed, frames, height, width, noise_std, supersample)
    into ``directory``; ``scene.json`` is written last, so an interrupted scene is re-rendered next time."""
    for sub in ("rgb", "depth", "planes", "lines"):
        (directory / sub).mkdir(parents=True, exist_ok=True)
    marker = directory / "scene.json"
    marker.unlink(missing_ok=True)
    # prior label maps cached from a previous render describe other images
    shutil.rmtree(directory / "priors", ignore_errors=True)
    frames, height, width = meta["frames"], meta["height"], meta["width"]
    scene = SyntheticScene(meta["seed"], height, width, frames, noise_std=meta["noise_std"],
                           supersample=meta["supersample"])
    K = scene.K
    (directory / "intrinsics.txt").write_text(
        f"{K[0, 0]:.10g} {K[1, 1]:.10g} {K[0, 2]:.10g} {K[1, 2]:.10g} {width} {height}\n")
    rows = scene.poses[:, :3, :].reshape(frames, 12).numpy()
    (directory / "poses.txt").write_text("".join(" ".join(f"{x:.10f}" for x in r) + "\n" for r in rows))
    for f in range(frames):
        write_frame(directory, f, scene.render(f))
        if on_frame is not None:
            on_frame(1)
    marker.write_text(json.dumps(meta, indent=1) + "\n")
