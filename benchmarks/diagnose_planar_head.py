"""What trained runs predict on the synthetic test split: depth spread and the planar head's c~.

For each run folder (its ``model.pt``, the weights a finished ``plnet ablate`` run keeps, or else
``checkpoints/last.pt``) this evaluates every ``--every``-th test image of a synthetic root and
reports AbsRel (per-image median scaling), the standard deviation of log depth per image
(prediction and ground truth), the depth contrast (per image, the least-squares slope of the
predicted log depth against the true log depth: 1 when the prediction spans the room's depth as
the truth does, 0 for a constant map, below 1 when it is squeezed towards one depth; mean over the
images), and, for the planar head, the median |c~| and the
quantiles of cos(c~, p). c~ is the raw 3-channel output and p the pixel's ray. Eq. 8 gives
inverse depth |c~| |p| (1 + cos): a fronto-parallel plane needs c~ along the ray (cos = 1), and a
plane seen at a grazing angle needs a large c~ nearly opposite to it (cos -> -1). Prints a table
and writes JSON.

    python benchmarks/diagnose_planar_head.py --data WORK/data WORK/runs/b_seed0 WORK/runs/l_seed0
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from plnet_plugin.baseline.checkpoint import load_depth_model
from plnet_plugin.data.sequence import SyntheticIndoor
from plnet_plugin.geometry import pixel_rays
from plnet_plugin.priors.sampler import PriorMaskSampler


def split_batch(root: Path, split: str, height: int, width: int, every: int,
                keys: tuple[str, ...] = ("color", "K", "depth_gt")) -> dict:
    """``keys`` (colour, K and depth by default) and room name of every ``every``-th frame of one
    split of a synthetic root."""
    dataset = SyntheticIndoor(root, split, height=height, width=width, frames=1)
    samples = [dataset[i] for i in range(0, len(dataset), every)]
    batch = torch.utils.data.default_collate([{k: s[k] for k in keys} for s in samples])
    batch["color"] = batch["color"][:, 0] if batch["color"].ndim == 5 else batch["color"]
    batch["room"] = [Path(s["image_path"]).parts[-3] for s in samples]
    return batch


def write_report(out: Path, rows: list, batch: dict, args: argparse.Namespace, script: str, flags: str,
                 **fields) -> None:
    """Write a diagnostic's JSON to ``out`` and say so: its ``rows``, the number of images, any
    ``fields``, the data, the resolution and the command (``python benchmarks/<script>``, the runs,
    then ``flags``)."""
    report = {"rows": rows, "images": int(batch["color"].shape[0]), **fields, "data": str(args.data),
              "resolution": [args.height, args.width], "command": f"python benchmarks/{script} "
              + " ".join(str(r) for r in args.runs) + flags}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {out}")


def depth_contrast(depth: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Per image (B,), the least-squares slope of log ``depth`` against log ``gt`` over ``valid``
    (all (B, 1, H, W)): cov(log d, log g) / var(log g)."""
    weight = valid.to(depth.dtype)
    count = weight.sum((1, 2, 3), keepdim=True)
    centred_d, centred_g = (
        log - (log * weight).sum((1, 2, 3), keepdim=True) / count
        for log in (depth.clamp_min(1e-6).log(), gt.clamp_min(1e-6).log())
    )
    return (centred_d * centred_g * weight).sum((1, 2, 3)) / (centred_g.square() * weight).sum((1, 2, 3))


def run_weights(run: Path) -> Path:
    """The weights of a run folder: ``model.pt`` where it has one, else ``checkpoints/last.pt``."""
    return run / "model.pt" if (run / "model.pt").is_file() else run / "checkpoints" / "last.pt"


def load_run(run: Path) -> torch.nn.Module:
    """A run's depth network (:func:`run_weights`) on the CPU, in eval mode."""
    model, _ = load_depth_model(run_weights(run), map_location="cpu")
    return model.eval()


def predict(run: Path, batch: dict) -> dict:
    """Scale-0 outputs (``depth``, and ``raw`` for the planar head) of a run's weights on ``batch``, on the CPU."""
    model = load_run(run)
    with torch.no_grad():
        return model(batch["color"], batch["K"])[0]


def add_pseudo_labels(batch: dict) -> None:
    """Put the pseudo labels that training draws its sets from (superpixels and LSD lines of the
    paper's parameters, computed afresh) into ``batch`` as ``plane_labels`` and ``line_labels``."""
    labeller = PriorMaskSampler(cache=False)
    pseudo = [labeller.labels(image) for image in batch["color"]]
    batch["plane_labels"] = torch.stack([torch.from_numpy(plane).long() for plane, _ in pseudo])
    batch["line_labels"] = torch.stack([torch.from_numpy(line).long() for _, line in pseudo])


def diagnose(run: Path, batch: dict) -> dict:
    out = predict(run, batch)
    depth, gt = out["depth"], batch["depth_gt"]
    valid = gt > 0
    scale = torch.stack([g[v].median() / d[v].median() for d, g, v in zip(depth, gt, valid)]).view(-1, 1, 1, 1)
    rel = ((depth * scale - gt).abs() / gt.clamp_min(1e-6)).where(valid, torch.nan)
    row = {"run": str(run), "abs_rel": float(rel.nanmean(dim=(1, 2, 3)).mean()),
           "log_depth_std": float(torch.stack([d[v].log().std() for d, v in zip(depth, valid)]).mean()),
           "gt_log_depth_std": float(torch.stack([g[v].log().std() for g, v in zip(gt, valid)]).mean()),
           "depth_contrast": float(depth_contrast(depth, gt, valid).mean())}
    if "raw" in out:
        raw = out["raw"]
        rays = pixel_rays(batch["K"].to(raw.dtype), *raw.shape[-2:])
        cos = (raw * rays).sum(1) / (raw.norm(dim=1) * rays.norm(dim=1)).clamp_min(1e-12)
        quantiles = torch.quantile(cos.flatten(), torch.tensor([0.1, 0.5, 0.9]))
        row |= {"raw_norm_median": float(raw.norm(dim=1).median()),
                "cos_q10": float(quantiles[0]), "cos_median": float(quantiles[1]), "cos_q90": float(quantiles[2]),
                "cos_negative_share": float((cos < 0).float().mean())}
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="run folders with model.pt or checkpoints/last.pt")
    parser.add_argument("--data", type=Path, required=True, help="synthetic root with a test split")
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--every", type=int, default=4, help="use every N-th test image (default: 4)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/planar_head_diagnosis.json"))
    args = parser.parse_args()
    batch = split_batch(args.data, "test", args.height, args.width, args.every)
    rows = [diagnose(run, batch) for run in args.runs]
    print(f"{'run':>24} {'AbsRel':>7} {'log-depth std':>13} {'(gt)':>6} {'contrast':>8} {'|c~| med':>8} {'cos q10/50/90':>16} {'cos<0':>6}")
    for r in rows:
        planar = (f"{r['raw_norm_median']:>8.3f} {r['cos_q10']:>5.2f}/{r['cos_median']:.2f}/{r['cos_q90']:.2f} "
                  f"{r['cos_negative_share']:>6.3f}") if "cos_median" in r else f"{'-':>8} {'-':>16} {'-':>6}"
        name = "/".join(Path(r["run"]).parts[-3:])
        print(f"{name:>24} {r['abs_rel']:>7.4f} {r['log_depth_std']:>13.3f} {r['gt_log_depth_std']:>6.3f} {r['depth_contrast']:>8.3f} {planar}")
    write_report(args.out, rows, batch, args, "diagnose_planar_head.py", f" --data {args.data} --every {args.every}")


if __name__ == "__main__":
    main()
