"""``plnet synth``: render the embedded synthetic indoor video dataset to disk.

Examples::

    plnet synth --out data/synthetic                       # 8 train scenes x 200 frames, 240x320
    plnet synth --out data/synthetic --split test          # held-out scenes (disjoint seeds)
    plnet synth --out /tmp/s --scenes 1 --frames 10 --height 60 --width 80 --preview /tmp/s.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

#: scenes per split when --scenes is not given
DEFAULT_SCENES = {"train": 8, "test": 2}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="dataset root; scenes go to OUT/SPLIT/scene_XXXX")
    parser.add_argument("--split", choices=("train", "test"), default="train",
                        help="train or test; the test split uses a disjoint seed range (default: train)")
    parser.add_argument("--scenes", type=int, default=None,
                        help=f"number of scenes (default: {DEFAULT_SCENES['train']} train, {DEFAULT_SCENES['test']} test)")
    parser.add_argument("--frames", type=int, default=200, help="frames per scene, 30 fps (default: 200)")
    parser.add_argument("--height", type=int, default=240, help="image height in pixels (default: 240)")
    parser.add_argument("--width", type=int, default=320, help="image width in pixels (default: 320)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (default: 0)")
    parser.add_argument("--noise", type=float, default=0.0,
                        help="std of Gaussian sensor noise on [0, 1] colours (default: 0, exact brightness constancy)")
    parser.add_argument("--supersample", type=int, default=3,
                        help="rays per pixel along each axis, odd; the colour averages them (default: 3, 9 rays)")
    parser.add_argument("--overwrite", action="store_true", help="re-render scenes that are already complete")
    parser.add_argument("--workers", type=int, default=1,
                        help="scenes rendered in parallel, one process each (default: 1; output does not depend on it)")
    parser.add_argument("--preview", type=Path, default=None,
                        help="also write a PNG contact sheet (rgb | depth | planes | lines) of the first scene")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def main(args: argparse.Namespace) -> int:
    from .synthetic.writer import scene_seed, write_synthetic_dataset

    scenes = DEFAULT_SCENES[args.split] if args.scenes is None else args.scenes
    dirs = write_synthetic_dataset(args.out, args.split, scenes, args.frames, args.height, args.width, args.seed,
                                   progress=not args.no_progress, noise_std=args.noise, supersample=args.supersample,
                                   overwrite=args.overwrite, workers=args.workers)
    if args.preview is not None:
        import cv2

        from .synthetic.preview import preview_sheet
        from .synthetic.render import SyntheticScene

        scene = SyntheticScene(scene_seed(args.split, args.seed, 0), args.height, args.width, args.frames,
                               noise_std=args.noise, supersample=args.supersample)
        picks = sorted({0, args.frames // 3, 2 * args.frames // 3})
        args.preview.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(args.preview), preview_sheet(scene, picks)[..., ::-1])
    print(f"wrote {len(dirs)} scene(s) x {args.frames} frames to {Path(args.out) / args.split}")
    return 0
