"""How much one set of held-out rooms says: AbsRel of trained runs on train, test and validation rooms.

For each run folder (``<run>/checkpoints/last.pt``) this reports the AbsRel (per-image median
scaling, :func:`plnet_plugin.metrics.depth.depth_errors_per_image`) on

- the *train* split of ``--data`` (every ``--train-every``-th frame): how well the run fits the
  rooms it was trained on;
- the *test* split of ``--data``, overall and per room (mean, lowest and highest room);
- a *validation* split of other rooms, rendered into ``--val`` on first use from train-range seeds
  (``--val-seed`` and up, far from the train rooms), used to choose settings without the test set.

Prints a table and writes JSON.

    python benchmarks/diagnose_generalisation.py --data WORK/data --val WORK/val WORK/runs/b_seed0 WORK/runs/l_seed0
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

# a sibling script: benchmarks/ is on sys.path when this one runs
from diagnose_planar_head import split_batch

from plnet_plugin.baseline.checkpoint import load_depth_model
from plnet_plugin.data.synthetic.writer import write_synthetic_dataset
from plnet_plugin.metrics.depth import depth_errors_per_image


def abs_rel(model: torch.nn.Module, batch: dict, chunk: int = 40) -> torch.Tensor:
    """Per-image AbsRel (median scaling, 0.01-10 m) of ``model`` on ``batch``."""
    with torch.no_grad():
        depth = torch.cat([model(batch["color"][i:i + chunk], batch["K"][i:i + chunk])[0]["depth"]
                           for i in range(0, len(batch["color"]), chunk)])
    return depth_errors_per_image(depth, batch["depth_gt"])["abs_rel"].float()


def per_room(errors: torch.Tensor, rooms: list[str]) -> dict[str, float]:
    means = {room: float(errors[[r == room for r in rooms]].mean()) for room in sorted(set(rooms))}
    values = torch.tensor(list(means.values()))
    return {"rooms": len(means), "room_mean": float(values.mean()), "room_min": float(values.min()),
            "room_max": float(values.max()), "room_std": float(values.std())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="run folders with checkpoints/last.pt")
    parser.add_argument("--data", type=Path, required=True, help="synthetic root with train and test splits")
    parser.add_argument("--val", type=Path, required=True, help="validation root (rendered here when absent)")
    parser.add_argument("--val-seed", type=int, default=300, help="seed of the first validation room")
    parser.add_argument("--val-scenes", type=int, default=32)
    parser.add_argument("--val-frames", type=int, default=10)
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--train-every", type=int, default=12, help="use every N-th train frame (default: 12)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/generalisation.json"))
    args = parser.parse_args()
    write_synthetic_dataset(args.val, "train", scenes=args.val_scenes, frames=args.val_frames, height=args.height,
                            width=args.width, seed=args.val_seed, progress=False)
    batches = {"train": split_batch(args.data, "train", args.height, args.width, args.train_every),
               "test": split_batch(args.data, "test", args.height, args.width, 1),
               "val": split_batch(args.val, "train", args.height, args.width, 1)}
    rows = []
    for run in args.runs:
        model, _ = load_depth_model(run / "checkpoints" / "last.pt", map_location="cpu")
        model.eval()
        errors = {split: abs_rel(model, batch) for split, batch in batches.items()}
        rows.append({"run": str(run), **{f"{split}_abs_rel": float(e.mean()) for split, e in errors.items()},
                     **{f"test_{k}": v for k, v in per_room(errors["test"], batches["test"]["room"]).items()}})
    print(f"{'run':>28} {'train':>7} {'test':>7} {'val':>7} {'test rooms min/max (std)':>26}")
    for r in rows:
        name = "/".join(Path(r["run"]).parts[-2:])
        print(f"{name:>28} {r['train_abs_rel']:>7.4f} {r['test_abs_rel']:>7.4f} {r['val_abs_rel']:>7.4f} "
              f"{r['test_room_min']:>11.3f}/{r['test_room_max']:.3f} ({r['test_room_std']:.3f})")
    report = {"rows": rows, "images": {split: len(b["color"]) for split, b in batches.items()},
              "data": str(args.data), "val": str(args.val), "resolution": [args.height, args.width],
              "command": "python benchmarks/diagnose_generalisation.py --data " + f"{args.data} --val {args.val} "
              + " ".join(str(r) for r in args.runs)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
