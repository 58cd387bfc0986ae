"""``plnet synth``: render the embedded synthetic indoor video dataset to disk.

Scenes already complete with the same settings are kept, an interrupted render resumes at its
last frame, and a folder holding scenes of other settings (size, frames, seed, noise, number of
scenes) is refused unless ``--overwrite`` is given. The last line says what was kept and what was
rendered.

Examples::

    plnet synth --out data/synthetic                       # 8 train scenes x 200 frames, 240x320
    plnet synth --out data/synthetic --split test          # held-out scenes (disjoint seeds)
    plnet synth --out /tmp/s --scenes 1 --frames 10 --height 60 --width 80 --preview /tmp/s.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .synthetic.trajectory import CAMERA_MOTIONS

#: scenes per split when --scenes is not given
DEFAULT_SCENES = {"train": 8, "test": 2}


def _odd(text: str) -> int:
    from plnet_plugin.arguments import int_at_least

    value = int_at_least(1)(text)
    if value % 2 == 0:
        raise argparse.ArgumentTypeError(f"must be odd, got {value}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from plnet_plugin.arguments import float_at_least, int_at_least, output_dir, output_file

    positive = int_at_least(1)
    parser.add_argument("--out", type=output_dir, required=True, help="dataset root; scenes go to OUT/SPLIT/scene_XXXX")
    parser.add_argument("--split", choices=("train", "test"), default="train",
                        help="train or test; the test split uses a disjoint seed range")
    parser.add_argument("--scenes", type=positive, default=None,
                        help=f"number of scenes (default: {DEFAULT_SCENES['train']} train, {DEFAULT_SCENES['test']} test)")
    parser.add_argument("--frames", type=positive, default=200, help="frames per scene, 30 fps")
    parser.add_argument("--height", type=positive, default=240, help="image height in pixels")
    parser.add_argument("--width", type=positive, default=320, help="image width in pixels")
    parser.add_argument("--seed", type=int_at_least(0), default=0, help="base seed")
    parser.add_argument("--noise", type=float_at_least(0.0), default=0.0,
                        help="std of Gaussian sensor noise on [0, 1] colours (0: exact brightness constancy)")
    parser.add_argument("--supersample", type=_odd, default=3,
                        help="rays per pixel along each axis, odd; the colour averages them (3: 9 rays)")
    parser.add_argument("--camera", choices=tuple(CAMERA_MOTIONS), default="handheld",
                        help="camera-motion preset: handheld (slow, turning to face the room) or walk (walking pace, "
                             "steady heading: more depth-dependent parallax)")
    parser.add_argument("--overwrite", action="store_true",
                        help="re-render every scene, also those complete with these or other settings")
    parser.add_argument("--workers", type=positive, default=1,
                        help="scenes rendered in parallel, one process each (the output does not depend on it)")
    parser.add_argument("--preview", type=output_file, default=None,
                        help="also write a PNG contact sheet (rgb | depth | planes | lines) of the first scene (default: none)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def plan_summary(plans: list, frames: int) -> str:
    """What a render kept and rendered, e.g. ``"2 scene(s) kept (complete with these settings), 6 rendered"``."""
    keep = sum(plan.action == "keep" for plan in plans)
    resumed = [plan for plan in plans if plan.action == "resume"]
    rendered = sum(plan.action in ("render", "resume") for plan in plans)
    parts = [f"{keep} scene(s) kept (complete with these settings)", f"{rendered} rendered"]
    if resumed:
        parts[-1] += f" ({len(resumed)} resumed at frame {', '.join(str(p.done) for p in resumed)} of {frames})"
    return ", ".join(parts)


def main(args: argparse.Namespace) -> int:
    from .synthetic.writer import (
        DatasetMismatchError,
        mismatch_message,
        plan_synthetic_dataset,
        scene_seed,
        write_synthetic_dataset,
    )

    scenes = DEFAULT_SCENES[args.split] if args.scenes is None else args.scenes
    settings = dict(noise_std=args.noise, supersample=args.supersample, camera=args.camera, overwrite=args.overwrite)
    plans = plan_synthetic_dataset(args.out, args.split, scenes, args.frames, args.height, args.width, args.seed,
                                   **settings)
    mismatch = mismatch_message(plans)
    if mismatch is not None and not args.overwrite:
        raise DatasetMismatchError(f"{mismatch}; pass --overwrite to re-render the set, or choose another --out")
    plans = plans[:scenes]
    write_synthetic_dataset(args.out, args.split, scenes, args.frames, args.height, args.width, args.seed,
                            progress=not args.no_progress, workers=args.workers, **settings)
    if args.preview is not None:
        import cv2

        from .synthetic.preview import preview_sheet
        from .synthetic.render import SyntheticScene
        from .synthetic.scene import scene_config

        scene = SyntheticScene(scene_seed(args.split, args.seed, 0), args.height, args.width, args.frames,
                               noise_std=args.noise, supersample=args.supersample, config=scene_config(args.camera))
        picks = sorted({0, args.frames // 3, 2 * args.frames // 3})
        args.preview.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(args.preview), preview_sheet(scene, picks)[..., ::-1])
        print(f"preview: {args.preview}")
    print(f"{Path(args.out) / args.split}: {scenes} scene(s) x {args.frames} frames at {args.height}x{args.width}; "
          f"{plan_summary(plans, args.frames)}")
    return 0
