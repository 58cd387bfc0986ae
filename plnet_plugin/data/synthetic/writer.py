"""Write synthetic scenes in the on-disk sequence layout every reader understands.

::

    <out>/<split>/scene_0000/
        rgb/000000.png      8-bit RGB
        depth/000000.png    16-bit millimetres (z depth), 0 = invalid
        planes/000000.png   16-bit plane instance ids, 0 = not planar
        lines/000000.json   {"segments": [{"p3d": [[X,Y,Z],[X,Y,Z]], "p2d": [[u,v],[u,v]]}, ...]}
        intrinsics.txt      fx fy cx cy width height
        poses.txt           12 numbers per frame: camera-to-world [R | t], row-major
        scene.json          generator parameters of the complete scene

A scene is rendered into a hidden folder beside it (``.scene_0000.partial``, with ``render.json``
holding its parameters) and renamed into place when complete, so readers never see a partial
scene; an interrupted render resumes at its last frame when called again with the same
parameters. A folder holding complete scenes of other parameters is refused
(:class:`DatasetMismatchError`) unless ``overwrite=True``.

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
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from .render import SyntheticScene
from .scene import scene_config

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


class DatasetMismatchError(ValueError):
    """A folder already holds complete scenes rendered with other settings."""


@dataclass(frozen=True)
class ScenePlan:
    """What :func:`write_synthetic_dataset` does with one scene folder.

    Attributes:
        directory: the scene folder ``<out>/<split>/scene_XXXX``.
        meta: the parameters it is rendered with (written to ``scene.json``).
        action: ``"keep"`` (complete with these parameters), ``"render"``, ``"resume"`` (an
            interrupted render with these parameters, continued at frame ``done``) or
            ``"mismatch"`` (complete with the parameters ``stored``, or a scene beyond ``scenes``).
        done: frames already rendered (``resume``).
        stored: the folder's ``scene.json`` (``mismatch``).
    """

    directory: Path
    meta: dict | None
    action: str
    done: int = 0
    stored: dict | None = None


def _partial_dir(directory: Path) -> Path:
    """Where a scene is rendered before it is renamed into place (hidden: readers never list it)."""
    return directory.with_name(f".{directory.name}.partial")


def _read_json(path: Path) -> dict | None:
    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return value if isinstance(value, dict) else None


def plan_synthetic_dataset(
    out: str | Path, split: str, scenes: int, frames: int, height: int, width: int, seed: int = 0,
    *, noise_std: float = 0.0, supersample: int = 3, camera: str = "handheld", overwrite: bool = False,
) -> list[ScenePlan]:
    """What :func:`write_synthetic_dataset` would do with each scene folder (same arguments); the
    folders of ``<out>/<split>`` beyond ``scenes`` come last, as ``"mismatch"``."""
    for name, value in (("scenes", scenes), ("frames", frames), ("height", height), ("width", width),
                        ("supersample", supersample)):
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int, got {value!r}")
    if not 0 <= seed < TEST_SEED_OFFSET - scenes:
        raise ValueError(f"seed must be in [0, {TEST_SEED_OFFSET - scenes}) to keep splits disjoint, got {seed}")
    scene_config(camera)  # raises ValueError naming the presets
    root = Path(out) / split
    plans = []
    for i in range(scenes):
        directory = root / f"scene_{i:04d}"
        meta = {"generator_version": GENERATOR_VERSION, "seed": scene_seed(split, seed, i), "frames": frames,
                "height": height, "width": width, "noise_std": noise_std, "supersample": supersample,
                "camera": camera}
        stored = _read_json(directory / "scene.json")
        partial = _partial_dir(directory)
        if overwrite or stored is None:
            done = 0 if overwrite else _resume_at(partial, meta)
            plans.append(ScenePlan(directory, meta, "resume" if done else "render", done))
        elif stored == meta:
            plans.append(ScenePlan(directory, meta, "keep"))
        else:
            plans.append(ScenePlan(directory, meta, "mismatch", stored=stored))
    if root.is_dir():
        extra = sorted(p for p in root.glob("scene_*") if p.is_dir() and p not in {plan.directory for plan in plans})
        plans += [ScenePlan(p, None, "mismatch", stored=_read_json(p / "scene.json")) for p in extra]
    return plans


def mismatch_message(plans: list[ScenePlan]) -> str | None:
    """One line naming the scene folders whose settings differ from the requested ones, or None."""
    bad = [plan for plan in plans if plan.action == "mismatch"]
    if not bad:
        return None
    first = bad[0]
    if first.meta is None:
        why = "is not part of the requested set (fewer --scenes than the folder holds)"
    else:
        stored = first.stored or {}
        diff = ", ".join(f"{k} {stored.get(k)!r} (asked {v!r})" for k, v in first.meta.items() if stored.get(k) != v)
        why = f"was rendered with other settings: {diff}"
    more = f" (and {len(bad) - 1} more scene folder(s))" if len(bad) > 1 else ""
    return f"{first.directory} {why}{more}"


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
    camera: str = "handheld",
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
        camera: camera-motion preset (:data:`CAMERA_MOTIONS`): ``"handheld"``, a slow walk that
            keeps turning to face the room, or ``"walk"``, walking pace with a steady heading
            (``docs/synthetic.md`` measures the parallax of each).
        overwrite: re-render every scene and delete the split's scene folders beyond ``scenes``.
            By default complete scenes of the same parameters are kept (so calling this on first
            use is cheap the second time), interrupted renders resume, and complete scenes of
            other parameters (or more scenes than ``scenes``) raise :class:`DatasetMismatchError`.
        workers: scenes rendered in parallel, one single-threaded process each (the files do not
            depend on it). With 1, this process renders with one torch thread (restored after).

    Returns:
        The scene directories, in order.
    """
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive int, got {workers!r}")
    plans = plan_synthetic_dataset(out, split, scenes, frames, height, width, seed, noise_std=noise_std,
                                   supersample=supersample, camera=camera, overwrite=overwrite)
    message = mismatch_message(plans)
    if message is not None and not overwrite:
        raise DatasetMismatchError(f"{message}; re-render the set with overwrite=True (plnet synth --overwrite) "
                                   "or choose another folder")
    for plan in plans[scenes:]:  # --overwrite: the folders beyond ``scenes`` are not part of the set
        shutil.rmtree(plan.directory)
    plans = plans[:scenes]
    jobs = [(plan.directory, plan.meta) for plan in plans if plan.action in ("render", "resume")]
    initial = sum(frames if plan.action == "keep" else plan.done for plan in plans)
    bar = tqdm(total=scenes * frames, initial=initial, desc=f"synth {split}", unit="frame", disable=not progress)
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
            for rendered in pool.imap_unordered(_write_scene_job, jobs):
                bar.update(rendered)
    bar.close()
    return [plan.directory for plan in plans]


def _write_scene_job(job: tuple[Path, dict]) -> int:
    return write_scene(*job)


def _resume_at(partial: Path, meta: dict) -> int:
    """The frame an interrupted render of ``meta`` in ``partial`` continues at: its last frame whose
    four files all exist is redone (a kill may have cut one of them); 0 for other parameters."""
    if _read_json(partial / "render.json") != meta:
        return 0
    for f in range(meta["frames"]):
        name = f"{f:06d}"
        paths = (partial / "rgb" / f"{name}.png", partial / "depth" / f"{name}.png",
                 partial / "planes" / f"{name}.png", partial / "lines" / f"{name}.json")
        if not all(p.is_file() for p in paths):
            return max(0, f - 1)
    return meta["frames"] - 1


def write_scene(directory: Path, meta: dict, on_frame: Callable[[int], object] | None = None) -> int:
    """Render one scene described by ``meta`` (seed, frames, height, width, noise_std, supersample, camera)
    into ``directory``; returns the number of frames rendered.

    The frames go to a hidden folder beside it (``.scene_XXXX.partial``) that is renamed to
    ``directory`` once ``scene.json`` is written, so ``directory`` is either absent, the previous
    complete scene or the new complete scene. An interrupted render with the same parameters
    resumes at its last frame (each frame depends only on the seed and its index).
    """
    partial = _partial_dir(directory)
    start = _resume_at(partial, meta)
    if start == 0:
        shutil.rmtree(partial, ignore_errors=True)
    for sub in ("rgb", "depth", "planes", "lines"):
        (partial / sub).mkdir(parents=True, exist_ok=True)
    (partial / "render.json").write_text(json.dumps(meta, indent=1) + "\n")
    frames, height, width = meta["frames"], meta["height"], meta["width"]
    scene = SyntheticScene(meta["seed"], height, width, frames, noise_std=meta["noise_std"],
                           supersample=meta["supersample"], config=scene_config(meta["camera"]))
    K = scene.K
    (partial / "intrinsics.txt").write_text(
        f"{K[0, 0]:.10g} {K[1, 1]:.10g} {K[0, 2]:.10g} {K[1, 2]:.10g} {width} {height}\n")
    rows = scene.poses[:, :3, :].reshape(frames, 12).numpy()
    (partial / "poses.txt").write_text("".join(" ".join(f"{x:.10f}" for x in r) + "\n" for r in rows))
    for f in range(start, frames):
        write_frame(partial, f, scene.render(f))
        if on_frame is not None:
            on_frame(1)
    (partial / "render.json").unlink()
    (partial / "scene.json").write_text(json.dumps(meta, indent=1) + "\n")
    previous = directory.with_name(f".{directory.name}.previous")
    shutil.rmtree(previous, ignore_errors=True)
    if directory.exists():
        os.replace(directory, previous)
    os.replace(partial, directory)
    shutil.rmtree(previous, ignore_errors=True)
    return frames - start
