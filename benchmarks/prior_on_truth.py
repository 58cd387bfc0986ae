"""Where the priors' minimum lies: L_pc and L_lc of the true depth against trained runs' depth.

A prior that helps depth should score the true depth lower than the depth a network predicts.
This evaluates L_pc (Eq. 9) and L_lc (Eq. 10), with the points divided by each image's mean depth
as in training, on every ``--every``-th frame of a split (the training rooms by default), for the
true depth and for each run's prediction (its ``model.pt``), on two kinds of label:

- ``pseudo``: the superpixels and LSD line supports that training samples its sets in
  (:class:`~plnet_plugin.priors.sampler.PriorMaskSampler`, the paper's parameters);
- ``exact``: the rendered plane ids and rasterised visible 3-D segments, on which the true depth
  scores 0 up to rasterisation.

Each term is also split by where its sets fall: a set *straddles* when its points do not all lie
on one rendered plane (a superpixel across a plane boundary, a line support across an edge). The
same sets (one draw, ``--seed``) serve every depth map. ``--line-sides split`` draws L_lc's sets
on :func:`~plnet_plugin.line_sides.split_line_sides` of both kinds of line label, one side of
each line at a time, as ``TrainConfig.line_sides="split"`` trains them. Prints a table and writes
JSON.

    python benchmarks/prior_on_truth.py WORK/runs/b_seed0 WORK/runs/l_seed0 --data WORK/data
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from diagnose_planar_head import add_pseudo_labels, predict, split_batch, write_report
from plnet_plugin.geometry import backproject, pixel_rays
from plnet_plugin.line_sides import LINE_SIDES, split_line_sides
from plnet_plugin.losses.line import triangle_area2
from plnet_plugin.losses.plane import tetrahedron_volume6
from plnet_plugin.losses.point_sets import gather_sets, normalize_by_mean_depth
from plnet_plugin.sampling import LINE_SET_SIZE, PLANE_SET_SIZE, sample_point_sets

#: term -> (residual of a set, set size, sets per image, pseudo-label key, exact-label key)
TERMS = {"L_pc": (tetrahedron_volume6, PLANE_SET_SIZE, 512, "plane_labels", "plane_gt"),
         "L_lc": (triangle_area2, LINE_SET_SIZE, 128, "line_labels", "line_gt")}


def straddles(plane_ids: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Per set (B, S), whether its pixels ``idx`` (B, S, k) miss a rendered plane or span several."""
    ids = plane_ids.flatten(1).gather(1, idx.flatten(1)).view(idx.shape)
    return (ids != ids[..., :1]).any(-1) | (ids == 0).any(-1)


def set_residuals(depth: torch.Tensor, rays: torch.Tensor, idx: torch.Tensor, term: str) -> torch.Tensor:
    """Per set (B, S), the term's residual on camera points divided by each image's mean depth."""
    points = normalize_by_mean_depth(backproject(depth, rays))
    return TERMS[term][0](gather_sets(points, idx))


def summary(residuals: torch.Tensor, straddling: torch.Tensor) -> dict:
    """Mean residual over all sets, over the sets on one plane and over the straddling ones."""
    return {"value": float(residuals.mean()), "one_plane": float(residuals[~straddling].mean()),
            "straddling": float(residuals[straddling].mean()),
            "straddling_share_of_value": float(residuals[straddling].sum() / residuals.sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="*", help="run folders with model.pt or checkpoints/last.pt")
    parser.add_argument("--data", type=Path, required=True, help="synthetic root")
    parser.add_argument("--split", default="train", choices=("train", "test"))
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--every", type=int, default=24, help="use every N-th frame (default: 24)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--line-sides", choices=LINE_SIDES, default="both",
                        help="draw L_lc's sets anywhere in a line's support (default) or on one side at a time")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/prior_on_truth.json"))
    args = parser.parse_args()
    batch = split_batch(args.data, args.split, args.height, args.width, args.every,
                        keys=("color", "K", "depth_gt", "plane_gt", "line_gt"))
    add_pseudo_labels(batch)
    generator = torch.Generator().manual_seed(args.seed)
    draws = {}
    for term, (_, set_size, num_sets, pseudo_key, exact_key) in TERMS.items():
        for kind, key in (("pseudo", pseudo_key), ("exact", exact_key)):
            labels = split_line_sides(batch[key]) if term == "L_lc" and args.line_sides == "split" else batch[key]
            idx, valid = sample_point_sets(labels, num_sets, set_size, generator=generator)
            draws[term, kind] = (idx, valid, straddles(batch["plane_gt"], idx))
    rays = pixel_rays(batch["K"], args.height, args.width)
    depths = {"truth": batch["depth_gt"].clamp_min(0.01)}
    for run in args.runs:
        depths["/".join(run.parts[-2:])] = predict(run, batch)["depth"]
    rows = []
    for name, depth in depths.items():
        for (term, kind), (idx, valid, straddling) in draws.items():
            residuals = set_residuals(depth, rays, idx, term)[valid]
            rows.append({"depth": name, "term": term, "labels": kind,
                         "straddling_sets": float(straddling[valid].float().mean())}
                        | summary(residuals, straddling[valid]))
    truth = {(r["term"], r["labels"]): r["value"] for r in rows if r["depth"] == "truth"}
    print(f"{'depth':>24} {'term':>4} {'labels':>6} {'value':>8} {'/truth':>6} {'one plane':>9} {'straddling':>10} "
          f"{'sets straddling':>15} {'value from them':>15}")
    for r in rows:
        r["value_over_truth"] = r["value"] / truth[r["term"], r["labels"]] if truth[r["term"], r["labels"]] else None
        ratio = "" if r["value_over_truth"] is None else f"{r['value_over_truth']:.2f}"
        print(f"{r['depth']:>24} {r['term']:>4} {r['labels']:>6} {r['value']:>8.5f} {ratio:>6} {r['one_plane']:>9.5f} "
              f"{r['straddling']:>10.5f} {r['straddling_sets']:>15.3f} {r['straddling_share_of_value']:>15.2f}")
    write_report(args.out, rows, batch, args, "prior_on_truth.py",
                 f" --data {args.data} --split {args.split} --every {args.every} --seed {args.seed}"
                 + (f" --line-sides {args.line_sides}" if args.line_sides != "both" else ""), split=args.split)


if __name__ == "__main__":
    main()
