"""Prior extraction benchmark: speed vs the reference pipeline, superpixel and LSD calibration.

Three tables on two sets of 288x384 indoor pictures: ``room``, the flat-shaded rooms with known
edges of ``plnet_plugin.experiments.room_images.room_image``, and ``rendered``, frames of the embedded synthetic
video generator (``plnet_plugin.data.synthetic.SyntheticScene``: textured floors, furniture, windows,
Lambertian lighting; skipped with a note when that module is not installed):

1. speed per image, one thread: ours (OpenCV graph segmentation + LSD + vectorised
   rasterisation) vs the reference pipeline (scikit-image ``felzenszwalb`` + LSD + a pure-Python
   per-pixel loop over each segment's bounding box, as the reference code assigns line pixels).
   The loop uses the same distance rule as ours, so both label maps are compared for equality.
   Reference timings: at 288x384 (same work as ours) with the loop on numpy scalars (``ref``,
   the research-code style) or on Python floats (``ref_float``, a lower bound), and "as shipped"
   (``ref_shipped``: LSD and the loop on the 448x608 cropped original, labels resized).
2. superpixels: region statistics of OpenCV ``k`` values vs scikit-image ``scale=100`` (the
   calibration behind ``DEFAULT_K``), at several sensor-noise levels.
3. LSD parameters: recall of the known long room edges for scale / refine choices.

Usage::

    python benchmarks/bench_priors.py [--images 10] [--repeats 3] [--out benchmarks/results/priors.json]

Noise is given in grey levels (0..255) for both sets (``SyntheticScene`` takes it on [0, 1]).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np
import torch

from plnet_plugin.experiments.room_images import region_overlap, room_image
from plnet_plugin.priors.lines import (
    detect_segments,
    extract_lines,
    rasterize_segments,
    segment_lengths,
)
from plnet_plugin.priors.superpixels import extract_superpixels, relabel_by_area



def pictures(source: str, seeds: range, noise: float, height: int = 288, width: int = 384) -> list[np.ndarray]:
    """RGB pictures: ``room`` (test scenes) or ``rendered`` (synthetic video, frame 25)."""
    if source == "room":
        return [room_image(seed, height, width, noise=noise)[0] for seed in seeds]
    from plnet_plugin.data.synthetic import SyntheticScene

    return [SyntheticScene(seed, height, width, num_frames=50, noise_std=noise / 255.0).render(25)["rgb"].numpy()
            for seed in seeds]


def available_sources() -> list[str]:
    try:
        import plnet_plugin.data.synthetic  # noqa: F401
    except ImportError as exc:
        print(f"note: rendered pictures skipped ({exc})")
        return ["room"]
    return ["room", "rendered"]


def reference_line_labels(segments: np.ndarray, height: int, width: int, distance: float = 1.0,
                          arithmetic: str = "math") -> np.ndarray:
    """Pure-Python per-pixel assignment, one segment at a time, as the reference code does.

    Visits every pixel of each segment's bounding box (grown by ``distance``), shortest segment
    first so the longest wins an overlap, and tests the distance to the finite segment.
    ``arithmetic="math"`` computes it with Python floats (the cheapest a per-pixel loop can be);
    ``"numpy"`` with small numpy vectors per pixel, the usual research-code style. (The
    reference's bounding box misses horizontal segments; this loop does not, so it does a little
    more work than the reference.)
    """
    labels = np.zeros((height, width), np.int32)
    order = np.argsort(-segment_lengths(segments.astype(np.float64)), kind="stable")[::-1]
    for index in order:
        x1, y1, x2, y2 = (float(value) for value in segments[index])
        a, ab = np.array([x1, y1]), np.array([x2 - x1, y2 - y1])
        bx, by = x2 - x1, y2 - y1
        length2 = bx * bx + by * by
        for y in range(max(0, math.ceil(min(y1, y2) - distance)), min(height - 1, math.floor(max(y1, y2) + distance)) + 1):
            for x in range(max(0, math.ceil(min(x1, x2) - distance)), min(width - 1, math.floor(max(x1, x2) + distance)) + 1):
                if arithmetic == "numpy":
                    p = np.array([x, y], dtype=np.float64)
                    t = 0.0 if length2 == 0 else np.clip(np.dot(p - a, ab) / length2, 0.0, 1.0)
                    near = np.linalg.norm(p - a - t * ab) < distance
                else:
                    t = 0.0 if length2 == 0 else min(1.0, max(0.0, ((x - x1) * bx + (y - y1) * by) / length2))
                    near = math.hypot(x - x1 - t * bx, y - y1 - t * by) < distance
                if near:
                    labels[y, x] = index + 1
    return labels


def _timed(function, *args, **kwargs):
    """``function(*args)`` and its (wall, process CPU) seconds as a length-2 array."""
    start = np.array([time.perf_counter(), time.process_time()])
    result = function(*args, **kwargs)
    return result, np.array([time.perf_counter(), time.process_time()]) - start


def speed(source: str, seeds: range, noise: float, repeats: int) -> dict:
    """Per-image milliseconds of each stage over pictures x repeats: wall-clock median and minimum,
    and the median process CPU time (less sensitive to other jobs on a shared machine).

    ``ours``: superpixels and lines of the 288x384 picture. ``ref``: the same work done the
    reference way at 288x384 (scikit-image, LSD scale 1, the per-pixel loop with numpy scalars,
    whose cost matches the ~0.4 s per image measured for the reference's loop); ``ref_float``:
    the same with the loop in Python floats (the cheapest a per-pixel loop can be, a lower bound);
    ``ref_shipped``: the reference as shipped, LSD and the numpy loop on the 448x608 cropped
    original, line labels resized to 288x384 (the picture is rendered at 448x608 and
    area-downsampled to 288x384 for the other columns).
    """
    from skimage.segmentation import felzenszwalb

    stages: dict[str, list[float]] = {}
    agree = True
    for large in pictures(source, seeds, noise, 448, 608):
        rgb = cv2.resize(large, (384, 288), interpolation=cv2.INTER_AREA)
        gray, gray_large = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), cv2.cvtColor(large, cv2.COLOR_RGB2GRAY)
        for _ in range(repeats):
            _, t_sp = _timed(extract_superpixels, rgb)
            (labels, segments), t_lines = _timed(extract_lines, rgb)
            _, t_raster = _timed(rasterize_segments, segments, *rgb.shape[:2])
            raw, t_fz = _timed(felzenszwalb, rgb, scale=100, sigma=0.5, min_size=50)
            relabel_by_area(raw, 1000)
            _, t_lsd = _timed(detect_segments, gray, 0.1, 1.0, "none")
            float_labels, t_loop_float = _timed(reference_line_labels, segments, *rgb.shape[:2], arithmetic="math")
            numpy_labels, t_loop = _timed(reference_line_labels, segments, *rgb.shape[:2], arithmetic="numpy")
            agree &= bool(np.array_equal(float_labels, labels)) and bool(np.array_equal(numpy_labels, labels))
            segments_large, t_lsd_large = _timed(detect_segments, gray_large, 0.1, 1.0, "none")
            large_labels, t_loop_large = _timed(reference_line_labels, segments_large, 448, 608, arithmetic="numpy")
            _, t_resize = _timed(cv2.resize, large_labels, (384, 288), interpolation=cv2.INTER_NEAREST)
            t_loop_large = t_loop_large + t_resize
            for key, value in (
                ("ours_superpixels", t_sp), ("ours_lines_incl_rasterize", t_lines), ("ours_rasterize", t_raster),
                ("ours_total", t_sp + t_lines), ("ref_felzenszwalb", t_fz), ("ref_lsd", t_lsd),
                ("ref_line_loop", t_loop), ("ref_total", t_fz + t_lsd + t_loop),
                ("ref_float_line_loop", t_loop_float), ("ref_float_total", t_fz + t_lsd + t_loop_float),
                ("ref_shipped_lsd_448x608", t_lsd_large), ("ref_shipped_line_loop_448x608", t_loop_large),
                ("ref_shipped_total", t_fz + t_lsd_large + t_loop_large),
            ):
                stages.setdefault(key, []).append(value)
    result = {}
    for key, values in stages.items():
        values = np.stack(values)  # (runs, 2): wall, process CPU
        result[f"{key}_ms"] = 1000 * float(np.median(values[:, 0]))
        result[f"{key}_min_ms"] = 1000 * float(np.min(values[:, 0]))
        result[f"{key}_cpu_ms"] = 1000 * float(np.median(values[:, 1]))
    for name in ("ref", "ref_float", "ref_shipped"):
        for suffix in ("", "_min", "_cpu"):
            result[f"speedup_vs_{name}{suffix}"] = result[f"{name}_total{suffix}_ms"] / result[f"ours_total{suffix}_ms"]
    result["line_labels_identical_to_reference_loop"] = agree
    return result


#: sensor-noise levels (grey levels) of the calibration, per picture source
CALIBRATION_NOISE = {"room": (2.0, 6.0, 10.0), "rendered": (0.0, 5.0)}


def superpixel_calibration(source: str, seeds: range, ks=(50, 75, 100, 125, 150, 200)) -> list[dict]:
    """Kept-region count, kept area and overlap with scikit-image scale=100, per OpenCV k."""
    from skimage.segmentation import felzenszwalb

    rows = []
    for noise in CALIBRATION_NOISE[source]:
        images = pictures(source, seeds, noise)
        reference = [relabel_by_area(felzenszwalb(rgb, scale=100, sigma=0.5, min_size=50), 1000) for rgb in images]
        rows.append({"source": source, "noise": noise, "method": "skimage scale=100", "regions": float(np.mean([r.max() for r in reference])),
                     "kept_fraction": float(np.mean([(r > 0).mean() for r in reference])), "overlap_sk_in_cv": 1.0, "overlap_cv_in_sk": 1.0})
        for k in ks:
            ours = [extract_superpixels(rgb, k=k) for rgb in images]
            rows.append({
                "source": source, "noise": noise, "method": f"opencv k={k}",
                "regions": float(np.mean([o.max() for o in ours])),
                "kept_fraction": float(np.mean([(o > 0).mean() for o in ours])),
                "overlap_sk_in_cv": float(np.mean([region_overlap(r, o) for r, o in zip(reference, ours)])),
                "overlap_cv_in_sk": float(np.mean([region_overlap(o, r) for r, o in zip(reference, ours)])),
            })
    return rows


def _points(segments: np.ndarray) -> np.ndarray:
    """Points every pixel along each segment -> (P, 2)."""
    out = []
    for x1, y1, x2, y2 in segments:
        t = np.linspace(0.0, 1.0, max(int(math.hypot(x2 - x1, y2 - y1)), 1) + 1)
        out.append(np.stack([x1 + t * (x2 - x1), y1 + t * (y2 - y1)], 1))
    return np.concatenate(out)


def _distance_to_segments(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(P,) distance of each point to the nearest of the finite segments."""
    a, b = segments[None, :, :2], segments[None, :, 2:]
    ab = b - a
    t = np.clip(((points[:, None] - a) * ab).sum(-1) / np.maximum((ab ** 2).sum(-1), 1e-12), 0, 1)
    return np.linalg.norm(points[:, None] - a - t[..., None] * ab, axis=-1).min(1)


def lsd_parameters(seeds: range, tolerance: float = 1.5) -> list[dict]:
    """Recall of known long, visible room edges and precision of kept segments, per LSD setting.

    Known edges: the room's surface boundaries longer than 1.2x the length threshold with a
    grey-level contrast of at least 10 across them (LSD sees the grey image).
    """
    rows = []
    for scale in (1.0, 0.8, 0.6):
        for refine in ("none", "standard"):
            recall, precision, kept = [], [], []
            for seed in seeds:
                rgb, _, edges = room_image(seed)
                gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
                lengths = segment_lengths(edges)
                middle = (edges[:, :2] + edges[:, 2:]) / 2
                normal = np.stack([edges[:, 1] - edges[:, 3], edges[:, 2] - edges[:, 0]], 1) / lengths[:, None]
                one, two = np.round(middle + 3 * normal).astype(int), np.round(middle - 3 * normal).astype(int)
                contrast = np.abs(gray[one[:, 1], one[:, 0]].astype(int) - gray[two[:, 1], two[:, 0]])
                known = edges[(lengths > 1.2 * 0.1 * math.hypot(*gray.shape)) & (contrast >= 10)]
                segments = detect_segments(gray, 0.1, scale, refine).astype(np.float64)
                kept.append(segments.shape[0])
                if segments.shape[0] == 0:
                    recall.append(0.0)
                    continue
                recall.append(float((_distance_to_segments(_points(known), segments) < tolerance).mean()))
                precision.append(float((_distance_to_segments(_points(segments), edges) < tolerance).mean()))
            rows.append({"scale": scale, "refine": refine, "kept_segments": float(np.mean(kept)),
                         "edge_recall": float(np.mean(recall)), "precision": float(np.mean(precision))})
    return rows


def _table(rows: list[dict]) -> str:
    keys = list(rows[0])
    cells = [[f"{row[k]:.3f}" if isinstance(row[k], float) else str(row[k]) for k in keys] for row in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    lines = ["  ".join(k.rjust(w) for k, w in zip(keys, widths))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(cell, widths)) for cell in cells]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=10, help="synthetic 288x384 pictures (seeds 0..N-1)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per picture")
    parser.add_argument("--noise", type=float, default=5.0, help="sensor noise of the speed pictures (grey levels)")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "priors.json")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    seeds = range(args.images)
    sources = available_sources()
    timing, calibration = {}, []
    for source in sources:
        timing[source] = speed(source, seeds, args.noise, args.repeats)
        print(f"speed per 288x384 {source} picture (median of {args.images} pictures x {args.repeats} runs, 1 thread)")
        t = timing[source]
        print(_table([{"stage": key[:-3], "median_ms": value, "min_ms": t[f"{key[:-3]}_min_ms"],
                       "cpu_median_ms": t[f"{key[:-3]}_cpu_ms"]}
                      for key, value in t.items() if key.endswith("_ms") and not key.endswith(("_min_ms", "_cpu_ms"))]))
        print("speedup (wall median / wall min / CPU median): " + ", ".join(
            f"vs {name} {t[f'speedup_vs_{name}']:.1f}x / {t[f'speedup_vs_{name}_min']:.1f}x / {t[f'speedup_vs_{name}_cpu']:.1f}x"
            for name in ("ref", "ref_float", "ref_shipped")))
        print("line labels identical to the reference loops: "
              f"{timing[source]['line_labels_identical_to_reference_loop']}\n")
    for source in sources:
        calibration += superpixel_calibration(source, seeds)
    print("superpixels: OpenCV k vs scikit-image felzenszwalb(scale=100, sigma=0.5, min_size=50), regions > 1000 px")
    print(_table(calibration))
    lsd = lsd_parameters(seeds)
    print("\nLSD: recall of known long room edges (within 1.5 px) and precision of kept segments")
    print(_table(lsd))
    result = {
        "benchmark": "priors",
        "image_size": [288, 384],
        "images": args.images,
        "repeats": args.repeats,
        "noise": args.noise,
        "threads": 1,
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "cpu_count": os.cpu_count(),
                    "cv2": cv2.__version__, "numpy": np.__version__},
        "speed": timing,
        "superpixel_calibration": calibration,
        "lsd_parameters": lsd,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
