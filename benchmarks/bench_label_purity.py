"""How pure are the superpixel pseudo labels L_pc samples from? Measured against the exact plane ids.

For every ``--every``-th frame of the train scenes of a synthetic root, the superpixels of
``plnet_plugin.extract_superpixels`` (the labels training uses) are compared with the rendered
plane ids: the share of pixels labelled, the share of labelled pixels that lie off their region's
majority plane, the share that lie in regions less than 90 % pure, and the share on curved
surfaces (plane id 0). A 4-point set of L_pc drawn across two planes pulls them towards one.
Prints a table and writes JSON.

    python benchmarks/bench_label_purity.py --data WORK/data
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

import plnet_plugin as pp


def frame_purity(rgb: np.ndarray, planes: np.ndarray) -> dict:
    """Pixel counts of one frame: labelled, off the region's majority plane, in impure regions, curved."""
    labels = pp.extract_superpixels(rgb)
    inside = labels > 0
    region, plane = labels[inside], planes[inside]
    pairs = np.unique(np.stack([region, plane]), axis=1, return_counts=True)
    (pair_region, pair_plane), counts = pairs
    size = np.bincount(region)
    majority = np.zeros_like(size)
    np.maximum.at(majority, pair_region, counts)
    kept = size > 0
    impure = kept & (majority < 0.9 * size)
    return {"pixels": int(labels.size), "labelled": int(inside.sum()),
            "off_majority": int((size - majority)[kept].sum()), "in_impure_regions": int(size[impure].sum()),
            "curved": int((plane == 0).sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="synthetic root with a train split")
    parser.add_argument("--every", type=int, default=24, help="use every N-th frame of each scene (default: 24)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/label_purity.json"))
    args = parser.parse_args()
    totals: dict[str, int] = {}
    frames = 0
    for scene in sorted((args.data / "train").glob("scene_*")):
        for path in sorted((scene / "rgb").glob("*.png"))[:: args.every]:
            rgb = np.ascontiguousarray(cv2.imread(str(path))[..., ::-1])
            planes = cv2.imread(str(scene / "planes" / path.name), cv2.IMREAD_UNCHANGED).astype(np.int64)
            for key, value in frame_purity(rgb, planes).items():
                totals[key] = totals.get(key, 0) + value
            frames += 1
    shares = {"labelled": totals["labelled"] / totals["pixels"]}
    shares |= {key: totals[key] / totals["labelled"] for key in ("off_majority", "in_impure_regions", "curved")}
    print(f"{frames} frames: labelled {shares['labelled']:.3f} of the pixels; of the labelled pixels "
          f"{shares['off_majority']:.3f} off their region's majority plane, {shares['in_impure_regions']:.3f} "
          f"in regions < 90 % pure, {shares['curved']:.3f} on curved surfaces")
    report = {"frames": frames, "shares": shares, "totals": totals, "data": str(args.data),
              "command": f"python benchmarks/bench_label_purity.py --data {args.data} --every {args.every}"}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
