"""``get_opts``: the option names and defaults of sc_depth_pl's ``config.py`` that the systems read."""

from __future__ import annotations

import argparse


def get_opts(args: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    parser.add_argument("--dataset_dir", type=str)
    parser.add_argument("--dataset_name", type=str, default="kitti", choices=["kitti", "nyu", "ddad", "bonn", "tum"])
    parser.add_argument("--sequence_length", type=int, default=3)
    parser.add_argument("--skip_frames", type=int, default=1)
    parser.add_argument("--model_version", type=str, default="v1", choices=["v1", "v2", "v3"])
    parser.add_argument("--resnet_layers", type=int, default=18)
    parser.add_argument("--ckpt_path", type=str, default=None)
    parser.add_argument("--photo_weight", type=float, default=1.0)
    parser.add_argument("--geometry_weight", type=float, default=0.1)
    parser.add_argument("--smooth_weight", type=float, default=0.1)
    parser.add_argument("--rot_t_weight", type=float, default=1.0)
    parser.add_argument("--rot_c_weight", type=float, default=1.0)
    parser.add_argument("--val_mode", type=str, default="depth", choices=["photo", "depth"])
    parser.add_argument("--mask_rank_weight", type=float, default=0.1)
    parser.add_argument("--normal_matching_weight", type=float, default=0.1)
    parser.add_argument("--normal_rank_weight", type=float, default=0.1)
    parser.add_argument("--no_auto_mask", action="store_true")
    parser.add_argument("--no_min_optimize", action="store_true")
    parser.add_argument("--batch_size", type=int, default=4)
    parser.add_argument("--lr", type=float, default=1e-4)
    return parser.parse_args([] if args is None else args)
