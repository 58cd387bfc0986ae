"""Where L_pc's and L_lc's gradient points: on the depth map, and in the depth network's weights.

For each run (its ``model.pt``) on training frames and the point sets that training draws there
(the superpixels and LSD supports of the paper's parameters; one draw serves every run), this
reports the cosine between each term's gradient and the gradient of the predicted depth's spread
(:func:`~plnet_plugin.baseline.spread_projection.depth_spread`, the standard deviation of log
depth per image), in two spaces:

- ``map``: the gradient with respect to the log depth of every pixel, against the squeeze
  direction (each image's log depth minus its mean), over the pixels that the sets touch;
- ``weights``: the gradient with respect to the depth network's weights, against the spread's.

A positive cosine means a step down the term lowers the spread. ``removed`` is the share of the
weight gradient's squared norm that ``keep_depth_spread`` projects out (cos², where cos > 0).
``contrast`` is the weight-space cosine against the depth contrast instead (the least-squares
slope of the predicted against the true log depth, which needs the truth; the spread does not).

    python benchmarks/prior_gradient.py WORK/runs/b_seed0 WORK/runs/d_seed0 --data WORK/data
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from diagnose_planar_head import add_pseudo_labels, depth_contrast, load_run, split_batch, write_report
from plnet_plugin.baseline.spread_projection import depth_spread
from plnet_plugin.geometry import backproject, pixel_rays
from plnet_plugin.losses.line import line_consistency
from plnet_plugin.losses.plane import plane_consistency
from plnet_plugin.sampling import LINE_SET_SIZE, PLANE_SET_SIZE, sample_point_sets

TERMS = {"L_pc": (plane_consistency, PLANE_SET_SIZE, 512, "plane_labels"),
         "L_lc": (line_consistency, LINE_SET_SIZE, 128, "line_labels")}


def cosine(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a * b).sum() / (a.norm() * b.norm()).clamp_min(1e-30))


def flat_grad(loss: torch.Tensor, params: list[torch.Tensor]) -> torch.Tensor:
    grads = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
    return torch.cat([torch.zeros_like(p).flatten() if g is None else g.flatten() for p, g in zip(params, grads)])


def map_cosine(depth: torch.Tensor, rays: torch.Tensor, keysets, term: str) -> float:
    """Cosine between the term's gradient in log depth and the squeeze direction, on the pixels it touches."""
    log_depth = depth.detach().log().requires_grad_(True)
    loss = TERMS[term][0](backproject(log_depth.exp(), rays), keysets=keysets)
    (grad,) = torch.autograd.grad(loss, log_depth)
    centred = log_depth.detach() - log_depth.detach().mean(dim=(2, 3), keepdim=True)
    return cosine(grad, centred * (grad != 0))


def weight_cosines(model: torch.nn.Module, batch: dict, rays: torch.Tensor, keysets: dict) -> dict:
    """Weight-space cosines of each term's gradient with the spread's and the contrast's."""
    params = [p for p in model.parameters() if p.requires_grad]
    depth = model(batch["color"], batch["K"])[0]["depth"]
    spread = flat_grad(depth_spread(depth), params)
    gt = batch["depth_gt"]
    contrast = flat_grad(depth_contrast(depth, gt, gt > 0).mean(), params)
    points = backproject(depth, rays)
    row = {"spread": float(depth_spread(depth.detach())), "map": {}, "weights": {}, "contrast": {}, "removed": {}}
    for term, (loss, *_) in TERMS.items():
        grad = flat_grad(loss(points, keysets=keysets[term]), params)
        row["weights"][term] = cosine(grad, spread)
        row["contrast"][term] = cosine(grad, contrast)
        row["removed"][term] = max(row["weights"][term], 0.0) ** 2
        row["map"][term] = map_cosine(depth, rays, keysets[term], term)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="run folders with model.pt or checkpoints/last.pt")
    parser.add_argument("--data", type=Path, required=True, help="synthetic root")
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--every", type=int, default=48, help="use every N-th training frame (default: 48)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/prior_gradient.json"))
    args = parser.parse_args()
    batch = split_batch(args.data, "train", args.height, args.width, args.every)
    add_pseudo_labels(batch)
    generator = torch.Generator().manual_seed(args.seed)
    keysets = {term: sample_point_sets(batch[key], num_sets, set_size, generator=generator)
               for term, (_, set_size, num_sets, key) in TERMS.items()}
    rays = pixel_rays(batch["K"], args.height, args.width)
    rows = []
    print(f"{'run':>28} {'spread':>6} {'term':>4} {'map':>7} {'weights':>7} {'contrast':>8} {'removed':>7}")
    for run in args.runs:
        row = {"run": "/".join(run.parts[-2:])} | weight_cosines(load_run(run), batch, rays, keysets)
        rows.append(row)
        for term in TERMS:
            print(f"{row['run']:>28} {row['spread']:>6.3f} {term:>4} {row['map'][term]:>+7.3f} "
                  f"{row['weights'][term]:>+7.3f} {row['contrast'][term]:>+8.3f} {row['removed'][term]:>7.3f}")
    write_report(args.out, rows, batch, args, "prior_gradient.py",
                 f" --data {args.data} --every {args.every} --seed {args.seed}")


if __name__ == "__main__":
    main()
