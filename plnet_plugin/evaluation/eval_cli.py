"""``plnet eval``: depth, flatness and straightness of a checkpoint on a test set.

A thin command line: it loads a checkpoint (:func:`plnet_plugin.baseline.checkpoint.load_depth_model`),
builds the test set (:func:`plnet_plugin.evaluation.test_sets.build_test_dataset`), evaluates it
(:func:`plnet_plugin.evaluation.loop.evaluate_model`) and writes ``metrics.json``,
``per_image.csv``, ``report.md`` and figures (:func:`plnet_plugin.evaluation.writing.write_evaluation`).
``--dataset scannet-pose`` scores the checkpoint's pose network instead
(:func:`plnet_plugin.evaluation.pose.evaluate_pose`).
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, replace
from pathlib import Path

import torch

from plnet_plugin.arguments import device, existing, existing_file, int_at_least, output_dir
from plnet_plugin.data.registry import EVAL_READERS, eval_reader
from plnet_plugin.errors import error_line
from plnet_plugin.evaluation.protocol import PROTOCOLS
from plnet_plugin.metrics import DEPTH_METRIC_NAMES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", type=existing_file, required=True,
                        help="checkpoint written by plnet train (RUN/checkpoints/last.pt)")
    parser.add_argument("--data", type=existing(), required=True,
                        help="test data: nyu2_test folder, labeled .mat, ScanNet folder, synthetic root")
    parser.add_argument("--dataset", default="auto", choices=["auto", *EVAL_READERS],
                        help="test set layout (default: guessed from --data); scannet-pose scores the pose network")
    parser.add_argument("--protocol", default=None, choices=["plnet", "p2net"], help="NYU protocol (default plnet)")
    parser.add_argument("--splits", type=existing_file, default=None,
                        help="official splits.mat for --dataset nyu-mat (default: splits.mat beside the .mat)")
    parser.add_argument("--out", type=output_dir, required=True, help="output folder")
    parser.add_argument("--device", type=device, default="cuda" if torch.cuda.is_available() else "cpu",
                        help="where the network and the metrics run")
    parser.add_argument("--max-images", type=int_at_least(1), default=None,
                        help="evaluate the first N images (pose: pairs) only (default: all)")
    parser.add_argument("--figures", type=int_at_least(0), default=4, help="images with figures")
    parser.add_argument("--prior-cache", type=output_dir, default=None,
                        help="folder caching pseudo prior labels (default OUT/priors)")
    parser.add_argument("--prior-cache-dir", type=output_dir, default=None, metavar="DIR",
                        help="DIR of plnet priors DATA --out DIR: read the test images' label maps there (the cache "
                             "beside the images is read without it; default: none)")
    parser.add_argument("--no-structure", action="store_true", help="depth metrics only")
    parser.add_argument("--clip-instances", action="store_true",
                        help="score only the plane/line pixels inside the evaluation mask (the Eigen crop on NYU); "
                             "default: whole instances, the mask selects the median-scaling pixels only (official)")
    parser.add_argument("--skip-bad", action="store_true",
                        help="skip test images that cannot be read, with a warning, instead of failing")
    parser.add_argument("--num-workers", type=int_at_least(0), default=0, help="DataLoader processes reading the images")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def structure_summary(results: dict) -> list[str]:
    """The flatness and straightness lines of the terminal summary, with the paper's metric names
    (Tab. 2: Avg Dev, Max Dev, R_plane / R_line)."""
    lines = []
    for key, kind, ratio in (("flatness", "plane", "R_plane"), ("straightness", "line", "R_line")):
        for labels, m in results[key].items():
            lines.append(f"{kind} ({labels} instances): Avg Dev {m['avg_dev']:.4f} m, Max Dev {m['max_dev']:.4f} m, "
                         f"{ratio} {m['ratio']:.4f} ({m['num_reliable']}/{m['num_instances']} reliable)")
    return lines


def _main_pose(args: argparse.Namespace) -> int:
    from plnet_plugin.baseline.runtime import resolve_device
    from plnet_plugin.evaluation.pose import evaluate_pose, load_pose_net
    from plnet_plugin.evaluation.writing import write_pose_evaluation

    device = resolve_device(args.device)
    net, (height, width) = load_pose_net(args.checkpoint, device)
    results = evaluate_pose(net, eval_reader("scannet-pose").reader()(args.data), height, width, device,
                            args.max_images, not args.no_progress)
    written = write_pose_evaluation(results, args.out, {"checkpoint": str(args.checkpoint), "data": str(args.data),
                                                        "protocol": "scannet-pose"})
    print(f"{results['num_pairs']} pairs: rot {results['mean_rot_deg']:.3f} deg, t dir {results['mean_t_deg']:.3f} deg, "
          f"t {results['mean_t_cm']:.3f} cm (means); wrote {written['metrics']}")
    return 0


def main(args: argparse.Namespace) -> int:
    from plnet_plugin.baseline.checkpoint import load_depth_model
    from plnet_plugin.baseline.runtime import resolve_device
    from plnet_plugin.images import ImageReadError
    from plnet_plugin.evaluation.loop import evaluate_model
    from plnet_plugin.evaluation.test_sets import build_test_dataset
    from plnet_plugin.evaluation.writing import write_evaluation

    if args.dataset == "scannet-pose":
        return _main_pose(args)
    device = resolve_device(args.device)
    model, config = load_depth_model(args.checkpoint, map_location=device)
    dataset, protocol_name = build_test_dataset(args.dataset, args.data, args.protocol, args.splits)
    protocol = PROTOCOLS[protocol_name]
    if args.no_structure:
        protocol = replace(protocol, structure_labels=())
    if args.clip_instances:
        protocol = replace(protocol, clip_instances=True)
    out = Path(args.out)
    try:
        results = evaluate_model(
            model, dataset, device, protocol, args.max_images, not args.no_progress, args.num_workers,
            args.prior_cache or out / "priors", args.figures, args.prior_cache_dir, skip_bad=args.skip_bad,
        )
    except ImageReadError as exc:
        if args.skip_bad:
            raise
        raise ImageReadError(f"{error_line(exc)} (--skip-bad skips unreadable test images)") from exc
    checkpoint = Path(args.checkpoint).resolve()
    run = checkpoint.parent.parent if checkpoint.parent.name == "checkpoints" else checkpoint.parent
    extra = {"checkpoint": str(args.checkpoint), "data": str(args.data), "protocol_config": asdict(protocol),
             "method": getattr(config, "method", None)}
    written = write_evaluation(results, out, run.name or "ours", extra)
    depth = results["depth"]
    skipped = f" ({len(results['skipped'])} unreadable skipped)" if results["skipped"] else ""
    print(f"{results['num_images']} images{skipped}, protocol {protocol.name}: "
          + ", ".join(f"{k} {depth[k]:.4f}" for k in DEPTH_METRIC_NAMES))
    for line in structure_summary(results):
        print(line)
    print(f"wrote {written['metrics']}, {written['per_image']}, {written['report']}")
    return 0
