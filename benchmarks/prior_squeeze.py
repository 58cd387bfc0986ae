"""How L_pc and L_lc answer a squeeze of the depth: their value as each image's log-depth contrast is scaled.

For a depth map d and a factor a, ``squeeze(d, a)`` keeps each image's mean log depth and
multiplies every deviation from it by a (a = 1: d itself, a = 0: one depth per image, the
fronto-parallel plane on which both terms are 0). For the depth that trained runs predict on the
test split (their ``model.pt``), and for the true depth with multiplicative noise, this reports
L_pc (Eq. 9) and L_lc (Eq. 10) on the test images' exact plane and line instances at a = 0.5, 1
and 1.5, and the elasticity d log L / d log a at a = 1 (by autograd): 1 means the term falls in
proportion to the contrast, so the cheapest way down its gradient is to squeeze the depth.

Two normalisations: ``image``, the points divided by each image's mean depth (the paper's, and the
plugin's default), and ``set``, each point set divided by its own mean depth, a counterfactual
that removes the larger weight of far sets (a set's volume grows as the cube of its depth).

    python benchmarks/prior_squeeze.py WORK/runs/b_seed0 WORK/runs/d_seed0 --data WORK/data
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from diagnose_planar_head import predict, split_batch, write_report
from plnet_plugin.geometry import backproject, pixel_rays
from plnet_plugin.losses.line import triangle_area2
from plnet_plugin.losses.plane import tetrahedron_volume6
from plnet_plugin.losses.point_sets import point_set_loss
from plnet_plugin.sampling import LINE_SET_SIZE, PLANE_SET_SIZE, sample_point_sets

TERMS = {"L_pc": (tetrahedron_volume6, PLANE_SET_SIZE, 512, "plane_gt"),
         "L_lc": (triangle_area2, LINE_SET_SIZE, 128, "line_gt")}
FACTORS = (0.5, 1.0, 1.5)


def squeeze(depth: torch.Tensor, a: torch.Tensor | float) -> torch.Tensor:
    """Depth (B, 1, H, W) with each image's log depth scaled by ``a`` about its mean."""
    log_depth = depth.clamp_min(1e-6).log()
    mean = log_depth.mean(dim=(2, 3), keepdim=True)
    return (mean + a * (log_depth - mean)).exp()


def per_set(residual):
    """``residual`` of point sets (..., k, 3) divided by their own mean depth first."""
    return lambda sets: residual(sets / sets[..., 2:3].mean(dim=-2, keepdim=True).clamp_min(1e-7))


def term_value(depth: torch.Tensor, rays: torch.Tensor, keysets, term: str, normalisation: str) -> torch.Tensor:
    """L_pc or L_lc of ``depth`` (B, 1, H, W) on fixed ``keysets``, normalised per ``image`` or per ``set``."""
    residual, set_size, num_sets, _ = TERMS[term]
    if normalisation == "set":
        residual = per_set(residual)
    return point_set_loss(backproject(depth, rays), None, residual, set_size, num_sets,
                          normalisation == "image", None, keysets)


def contrast_response(depth: torch.Tensor, rays: torch.Tensor, keysets, term: str, normalisation: str) -> dict:
    """The term at the ``FACTORS`` of :func:`squeeze` relative to a = 1, and d log L / d log a at a = 1."""
    a = torch.ones((), dtype=depth.dtype, requires_grad=True)
    value = term_value(squeeze(depth, a), rays, keysets, term, normalisation)
    (slope,) = torch.autograd.grad(value, a)
    with torch.no_grad():
        ratios = {f"L({f})/L(1)": float(term_value(squeeze(depth, f), rays, keysets, term, normalisation) / value)
                  for f in FACTORS if f != 1.0}
    return {"value": float(value.detach()), "elasticity": float(slope / value.detach())} | ratios


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="*", help="run folders with model.pt or checkpoints/last.pt")
    parser.add_argument("--data", type=Path, required=True, help="synthetic root with a test split")
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--every", type=int, default=4, help="use every N-th test image (default: 4)")
    parser.add_argument("--noise", type=float, default=0.03, help="std of the log-depth noise on the truth")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/prior_squeeze.json"))
    args = parser.parse_args()
    batch = split_batch(args.data, "test", args.height, args.width, args.every,
                        keys=("color", "K", "depth_gt", "plane_gt", "line_gt"))
    generator = torch.Generator().manual_seed(args.seed)
    rays = pixel_rays(batch["K"], args.height, args.width)
    keysets = {term: sample_point_sets(batch[labels], num_sets, set_size, generator=generator)
               for term, (_, set_size, num_sets, labels) in TERMS.items()}
    noise = torch.randn(batch["depth_gt"].shape, generator=generator) * args.noise
    depths = {f"truth x exp(N(0, {args.noise}^2))": batch["depth_gt"].clamp_min(0.01) * noise.exp()}
    for run in args.runs:
        depths["/".join(run.parts[-2:])] = predict(run, batch)["depth"]
    rows = [{"depth": name, "term": term, "normalisation": normalisation}
            | contrast_response(depth, rays, keysets[term], term, normalisation)
            for name, depth in depths.items() for term in TERMS for normalisation in ("image", "set")]
    print(f"{'depth':>34} {'term':>4} {'norm':>5} {'value':>8} {'dlogL/dloga':>11} {'L(0.5)/L':>8} {'L(1.5)/L':>8}")
    for r in rows:
        print(f"{r['depth']:>34} {r['term']:>4} {r['normalisation']:>5} {r['value']:>8.5f} {r['elasticity']:>+11.3f} "
              f"{r['L(0.5)/L(1)']:>8.3f} {r['L(1.5)/L(1)']:>8.3f}")
    write_report(args.out, rows, batch, args, "prior_squeeze.py",
                 f" --data {args.data} --every {args.every} --noise {args.noise} --seed {args.seed}")


if __name__ == "__main__":
    main()
