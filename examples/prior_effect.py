"""The prior-effect experiment: what L_cos, L_pc and L_lc add to the photometric loss alone.

Two synthetic clips (a target and its sources at t - k and t + k, rendered with 3 x 3 rays per
pixel, ``SyntheticScene(supersample=3)``) with their ground-truth poses and intrinsics. For each
target a plane-coefficient map c~ (B, 3, H, W) is optimised directly (no network), converted to
depth through PlanarHead's Eq. 6/8 conversion (:func:`plnet_plugin.coefficients_to_disparity`),
from the same noisy start: ground-truth depth times ``exp(noise * n)``, n smooth unit Gaussian
noise, with c~ parallel to the ray, so the start carries no surface orientation. The loss is the
photometric loss of the bundled baseline (SSIM + L1 through the ground-truth poses; per-pixel
minimum over the sources with auto-masking by default) plus, per variant, the prior terms with the
paper's weights (0.2 L_cos, 2.0 L_pc, 0.5 L_lc) through :class:`plnet_plugin.PLNetPriors`. As in
training, L_pc and L_lc use *pseudo* labels from the RGB target (Felzenszwalb superpixels and LSD
lines, :func:`plnet_plugin.extract_superpixels`, :func:`plnet_plugin.extract_lines`); the variant
``pe+lc(exact)`` gives L_lc the scored ground-truth line pixels instead, to tell the loss's effect
from the detector's coverage.

Each result is scored against the *exact* ground truth with
:func:`plnet_plugin.metrics.structure_metrics` (per-image median scaling): flatness on the
ground-truth planes (R_plane, Avg Dev; all planes, and the low-texture ones whose mean image
gradient is below ``low_texture_gradient``), straightness on the ground-truth segments longer than
a tenth of the diagonal (:func:`line_pixels`), and depth AbsRel / δ1
(:func:`plnet_plugin.metrics.depth_metrics`).

The photometric loss is blind where the image is uniform (a warped uniform patch matches at any
depth), so the photometric-only result keeps the start's bumps on textureless walls; the plane term
removes them. Run::

    python examples/prior_effect.py --out results/        # ~30 s of CPU time

It prints the table and writes ``prior_effect.json``; ``docs/experiments.md`` discusses the numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

import plnet_plugin as pp
from plnet_plugin.baseline.photometric import photometric_loss
from plnet_plugin.baseline.view_synthesis import warp_source
from plnet_plugin.data.synthetic import SyntheticScene
from plnet_plugin.metrics import depth_metrics, structure_metrics

@dataclass(frozen=True)
class Variant:
    """One row of the experiment: the prior weights (the paper's, Sec. 4.1, when on) and which line
    labels L_lc sees: ``"lsd"`` (the pseudo labels of training) or ``"exact"`` (the scored
    ground-truth line pixels, which separates what the loss does from what LSD finds)."""

    cos: float = 0.0
    pc: float = 0.0
    lc: float = 0.0
    line_labels: str = "lsd"


VARIANTS: dict[str, Variant] = {
    "pe": Variant(),
    "pe+cos": Variant(cos=0.2),
    "pe+pc": Variant(pc=2.0),
    "pe+lc": Variant(lc=0.5),
    "pe+lc(exact)": Variant(lc=0.5, line_labels="exact"),
    "pe+all": Variant(cos=0.2, pc=2.0, lc=0.5),
}

#: depth is capped here (as the 10 m range of Monodepth2 / P2Net): a pixel the photometric loss
#: alone sends to infinity would otherwise dominate every metric
MAX_DEPTH = 10.0

#: the columns of the printed table: (key in a result row, header)
COLUMNS = (
    ("abs_rel", "AbsRel"),
    ("a1", "d1"),
    ("plane_avg_dev", "plane AvgDev"),
    ("plane_ratio", "R_plane"),
    ("lowtex_plane_avg_dev", "low-tex AvgDev"),
    ("lowtex_plane_ratio", "low-tex R_plane"),
    ("line_avg_dev", "line AvgDev"),
    ("line_ratio", "R_line"),
)


@dataclass
class PriorEffectConfig:
    """Settings of the experiment (defaults: the committed run, ~20-40 s on one core).

    Attributes:
        scene_seeds: synthetic scenes used (one target clip from each ``targets`` frame of each).
        targets: target frame indices in each scene.
        frame_step: k, the sources are frames t - k and t + k.
        height, width: resolution of the rendered frames.
        iterations: optimiser steps per variant.
        optimizer: ``"adam"`` (default, the paper's optimiser) or ``"sgd"`` (momentum 0.9). With
            one free parameter per pixel, Adam's per-parameter normalisation turns the tiny
            photometric gradient of a textureless pixel into a full-size step, so the
            photometric-only result drifts away from its start; SGD follows the gradient's size.
            Both are reported in ``docs/experiments.md``.
        lr: learning rate on the raw coefficients c~ (Adam 1e-3; SGD about 1).
        noise: standard deviation of the log-depth noise of the initialisation.
        noise_blur: correlation length of that noise in pixels (Gaussian blur; 0 = per pixel).
        num_plane_sets, num_line_sets: N_p and N_l, drawn afresh every step. More than the
            paper's 512 and 128: the expectation of each loss is the same, but with one free
            parameter per pixel every labelled pixel should take part in most steps.
        photometric: ``"min"`` (per-pixel minimum over the sources with auto-masking, the
            baseline's) or ``"sum"`` (PLNet's mean per source summed): the minimum ignores the
            pixels that leave one source's view, which the sum would drag to wrong depths.
        low_texture_gradient: a ground-truth plane is "low-texture" when the mean absolute grey
            gradient (central differences, grey in [0, 1]) over its pixels is below this.
        line_tolerance: a pixel of a ground-truth segment's raster scores as a line pixel when its
            ground-truth 3-D point is within this many pixel footprints of the 3-D segment.
        min_line_length_ratio: scored ground-truth segments are longer than this fraction of
            the image diagonal (the line prior's rule).
        supersampling: rays per pixel along each axis (odd; ``SyntheticScene``'s ``supersample``).
        seed: seed of the initial noise and of the point-set draws (the same for every variant).
    """

    scene_seeds: tuple[int, ...] = (0, 1)
    targets: tuple[int, ...] = (10,)
    frame_step: int = 5
    height: int = 96
    width: int = 128
    iterations: int = 150
    optimizer: str = "adam"
    lr: float = 1e-3
    noise: float = 0.05
    noise_blur: float = 2.0
    num_plane_sets: int = 2048
    num_line_sets: int = 1024
    low_texture_gradient: float = 0.02
    photometric: str = "min"
    line_tolerance: float = 1.5
    min_line_length_ratio: float = 0.1
    supersampling: int = 3
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("frame_step", "height", "width", "iterations", "num_plane_sets", "num_line_sets"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("lr", "noise", "low_texture_gradient"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.optimizer not in ("adam", "sgd"):
            raise ValueError(f"optimizer must be 'adam' or 'sgd', got {self.optimizer!r}")
        if self.photometric not in ("min", "sum"):
            raise ValueError(f"photometric must be 'min' or 'sum', got {self.photometric!r}")
        if not self.scene_seeds or not self.targets:
            raise ValueError(f"scene_seeds and targets must be non-empty, got {self.scene_seeds}, {self.targets}")
        if min(self.targets) < self.frame_step:
            raise ValueError(f"targets must be >= frame_step ({self.frame_step}) so that frame t - k exists, got {self.targets}")


def load_clips(config: PriorEffectConfig) -> dict[str, torch.Tensor]:
    """Render the clips: a batch dict of targets, sources, GT poses, intrinsics and GT maps.

    Returns:
        ``target`` (B, 3, H, W) float in [0, 1]; ``sources`` (B, 2, 3, H, W); ``T`` (B, 2, 4, 4)
        target-to-source transforms from the ground-truth camera-to-world poses; ``K`` (B, 3, 3);
        ``depth_gt`` (B, 1, H, W) metres; ``plane_gt`` (B, H, W) exact plane ids; ``line_gt``
        (B, H, W) exact line pixels (:func:`line_pixels`); ``plane_labels`` / ``line_labels``
        (B, H, W) the pseudo labels (superpixels, LSD) of the targets.
    """
    keys = ("target", "sources", "T", "K", "depth_gt", "plane_gt", "line_gt", "plane_labels", "line_labels")
    clips: dict[str, list] = {key: [] for key in keys}
    k, f = config.frame_step, config.supersampling
    for scene_seed in config.scene_seeds:
        scene = SyntheticScene(scene_seed, config.height, config.width, num_frames=max(config.targets) + k + 1,
                               supersample=f)
        for t in config.targets:
            frames = [scene.render(i) for i in (t, t - k, t + k)]
            images = [frame["rgb"].permute(2, 0, 1).float() / 255.0 for frame in frames]
            pose_t = frames[0]["pose"]
            clips["target"].append(images[0])
            clips["sources"].append(torch.stack(images[1:]))
            clips["T"].append(torch.stack([torch.linalg.inv(frame["pose"]) @ pose_t for frame in frames[1:]]).float())
            clips["K"].append(frames[0]["K"].float())
            clips["depth_gt"].append(frames[0]["depth"][None])
            clips["plane_gt"].append(frames[0]["planes"])
            clips["line_gt"].append(line_pixels(frames[0], config.line_tolerance, config.min_line_length_ratio))
            rgb = frames[0]["rgb"].numpy()
            clips["plane_labels"].append(torch.from_numpy(pp.extract_superpixels(rgb).astype(np.int64)))
            clips["line_labels"].append(torch.from_numpy(pp.extract_lines(rgb)[0].astype(np.int64)))
    return {key: torch.stack(values) for key, values in clips.items()}


def line_pixels(frame: dict, tolerance: float, min_length_ratio: float) -> torch.Tensor:
    """Exact line labels (H, W) int64 of a rendered frame: the pixels within 1 px of a visible
    ground-truth segment longer than ``min_length_ratio`` of the image diagonal
    (:func:`plnet_plugin.rasterize_segments`) whose ground-truth 3-D point lies within
    ``tolerance`` pixel footprints (``tolerance * Z / fx``) of that 3-D segment.

    The length rule is the one of the line prior (PLNet keeps LSD segments longer than a tenth of
    the diagonal), so the scored lines are the kind the prior is about. The distance test drops
    the pixels beside an occluding edge that see the surface behind it: no depth map makes those
    collinear with the edge, so they would only add a floor to R_line.
    """
    depth, K = frame["depth"].double(), frame["K"]
    height, width = depth.shape
    p2d = np.array([s["p2d"] for s in frame["lines"]], dtype=np.float64).reshape(-1, 4)
    keep = np.hypot(p2d[:, 2] - p2d[:, 0], p2d[:, 3] - p2d[:, 1]) > min_length_ratio * math.hypot(height, width)
    p2d = p2d[keep]
    labels = torch.from_numpy(pp.rasterize_segments(p2d, height, width).astype(np.int64))
    if not len(p2d):
        return labels
    p3d = torch.tensor([s["p3d"] for s in frame["lines"]], dtype=torch.float64).reshape(-1, 2, 3)[torch.from_numpy(keep)]
    points = (pp.pixel_rays(K[None], height, width)[0] * depth).permute(1, 2, 0)  # (H, W, 3)
    ends = p3d[(labels - 1).clamp_min(0)]  # (H, W, 2, 3)
    a, direction = ends[..., 0, :], ends[..., 1, :] - ends[..., 0, :]
    t = ((points - a) * direction).sum(-1) / (direction * direction).sum(-1).clamp_min(1e-12)
    distance = torch.linalg.vector_norm(points - a - t.clamp(0, 1)[..., None] * direction, dim=-1)
    on_line = distance < tolerance * depth / K[0, 0]
    return torch.where(on_line & (labels > 0), labels, 0)


def low_texture_planes(image: torch.Tensor, plane_gt: torch.Tensor, threshold: float) -> torch.Tensor:
    """The ground-truth plane labels (B, H, W) restricted to planes of low image texture.

    The texture of a plane is the mean over its pixels of |dI/dx| + |dI/dy| of the grey image
    (central differences, replicate padding); planes below ``threshold`` keep their id, the others
    become 0.
    """
    grey = image.mean(1, keepdim=True)
    padded = F.pad(grey, (1, 1, 1, 1), mode="replicate")
    gradient = ((padded[..., 1:-1, 2:] - padded[..., 1:-1, :-2]).abs() + (padded[..., 2:, 1:-1] - padded[..., :-2, 1:-1]).abs()) / 2
    batch = plane_gt.shape[0]
    stride = int(plane_gt.max()) + 1
    ids = (torch.arange(batch).view(batch, 1, 1) * stride + plane_gt).reshape(-1)
    total = torch.bincount(ids, weights=gradient.reshape(-1).double(), minlength=batch * stride)
    count = torch.bincount(ids, minlength=batch * stride).clamp_min(1)
    low = (total / count) < threshold
    return torch.where(low[ids].view_as(plane_gt) & (plane_gt > 0), plane_gt, 0)


def noisy_start(depth_gt: torch.Tensor, config: PriorEffectConfig) -> torch.Tensor:
    """The initial depth: ``depth_gt * exp(noise * n)``, n Gaussian noise blurred over ``noise_blur``
    pixels (a Gaussian kernel of that standard deviation, 0 = white) and rescaled to unit variance."""
    generator = torch.Generator().manual_seed(config.seed)
    noise = torch.randn(depth_gt.shape, generator=generator, dtype=torch.float64)
    if config.noise_blur > 0:
        radius = math.ceil(3 * config.noise_blur)
        taps = torch.exp(-0.5 * (torch.arange(-radius, radius + 1, dtype=torch.float64) / config.noise_blur) ** 2)
        taps = taps / taps.sum()
        noise = F.conv2d(F.pad(noise, (radius,) * 4, mode="reflect"), taps.view(1, 1, 1, -1))
        noise = F.conv2d(noise, taps.view(1, 1, -1, 1))
        noise = noise / noise.std()
    return depth_gt * torch.exp(config.noise * noise).to(depth_gt.dtype)


def initial_coefficients(depth: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
    """Raw coefficients c~ = a p whose modulated form gives inverse depth 1 / ``depth`` (Eq. 8: c . p = 2 a |p|^2)."""
    return rays / (2.0 * depth * (rays * rays).sum(1, keepdim=True))


def optimise(clips: dict[str, torch.Tensor], variant: Variant, config: PriorEffectConfig) -> torch.Tensor:
    """Optimise c~ from the noisy start with L_pe + the weighted priors; returns the final depth (B, 1, H, W)."""
    H, W = config.height, config.width
    rays = pp.pixel_rays(clips["K"], H, W)
    generator = torch.Generator().manual_seed(config.seed)
    start = noisy_start(clips["depth_gt"], config)
    raw = initial_coefficients(start, rays).requires_grad_(True)
    priors = pp.PLNetPriors(pp.PriorWeights(cos=variant.cos, pc=variant.pc, lc=variant.lc), config.num_plane_sets,
                            config.num_line_sets)
    batch = {key: clips[key] for key in ("K", "plane_labels", "line_labels")}
    if variant.line_labels == "exact":
        batch["line_labels"] = clips["line_gt"]
    batch["image"] = clips["target"]
    if config.optimizer == "adam":
        optimizer = torch.optim.Adam([raw], lr=config.lr)
    else:
        optimizer = torch.optim.SGD([raw], lr=config.lr, momentum=0.9)
    B, S = clips["sources"].shape[:2]
    for _ in range(config.iterations):
        coeff, disp = pp.coefficients_to_disparity(raw, rays)
        depth = 1.0 / disp.clamp_min(1.0 / MAX_DEPTH)
        warped, _ = warp_source(clips["sources"].flatten(0, 1), depth.repeat_interleave(S, 0),
                                clips["T"].flatten(0, 1), clips["K"].repeat_interleave(S, 0))
        loss = photometric_loss(clips["target"], warped.view(B, S, 3, H, W), clips["sources"], mode=config.photometric)
        loss = loss + priors({"coeff": coeff, "depth": depth}, batch, generator=generator)["total"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        return 1.0 / pp.coefficients_to_disparity(raw, rays)[1].clamp_min(1.0 / MAX_DEPTH)


def score(depth: torch.Tensor, clips: dict[str, torch.Tensor], low_texture: torch.Tensor) -> dict[str, float]:
    """Depth and structure metrics of a depth map against the exact ground truth."""
    gt = clips["depth_gt"]
    rays = pp.pixel_rays(clips["K"], *gt.shape[-2:])
    row = {name: float(value) for name, value in depth_metrics(depth, gt).items() if name in ("abs_rel", "rmse", "a1")}
    for prefix, labels, kind in (("plane", clips["plane_gt"], "plane"), ("lowtex_plane", low_texture, "plane"),
                                 ("line", clips["line_gt"], "line")):
        metrics = structure_metrics(depth, gt, rays, labels, kind=kind)
        row[f"{prefix}_avg_dev"] = metrics["avg_dev"]
        row[f"{prefix}_ratio"] = metrics["ratio"]
        row[f"{prefix}_num_reliable"] = metrics["num_reliable"]
    return row


def run(config: PriorEffectConfig | None = None, variants: tuple[str, ...] = tuple(VARIANTS)) -> dict:
    """Run the variants (default config: :class:`PriorEffectConfig`); returns ``{"config": ...,
    "start": metrics of the noisy start, "lsd_lines": {"recall", "precision"} of the LSD pixels
    against the scored exact line pixels, "rows": [{"variant": name, metrics..., "seconds"}]}``."""
    config = config or PriorEffectConfig()
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ValueError(f"variants must be among {list(VARIANTS)}, got {unknown}")
    torch.manual_seed(config.seed)
    clips = load_clips(config)
    low_texture = low_texture_planes(clips["target"], clips["plane_gt"], config.low_texture_gradient)
    start = score(noisy_start(clips["depth_gt"], config), clips, low_texture)
    exact, lsd = clips["line_gt"] > 0, clips["line_labels"] > 0
    lsd_lines = {"recall": float((exact & lsd).sum() / exact.sum().clamp_min(1)),
                 "precision": float((exact & lsd).sum() / lsd.sum().clamp_min(1))}
    rows = []
    for name in variants:
        tic = time.perf_counter()
        row = {"variant": name, **score(optimise(clips, VARIANTS[name], config), clips, low_texture)}
        row["seconds"] = time.perf_counter() - tic
        rows.append(row)
    return {"config": dataclasses.asdict(config), "start": start, "lsd_lines": lsd_lines, "rows": rows}


def format_table(results: dict) -> str:
    """The results as a Markdown table (one row per variant, plus the noisy start)."""
    lines = ["| variant | " + " | ".join(h for _, h in COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    for name, row in [("start (noisy init)", results["start"])] + [(r["variant"], r) for r in results["rows"]]:
        lines.append(f"| {name} | " + " | ".join(f"{row[key]:.4f}" for key, _ in COLUMNS) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    defaults = PriorEffectConfig()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=None, help="folder for prior_effect.json")
    parser.add_argument("--iterations", type=int, default=defaults.iterations)
    parser.add_argument("--optimizer", choices=("adam", "sgd"), default=defaults.optimizer)
    parser.add_argument("--lr", type=float, default=defaults.lr)
    parser.add_argument("--noise", type=float, default=defaults.noise)
    parser.add_argument("--photometric", choices=("min", "sum"), default=defaults.photometric)
    parser.add_argument("--scene-seeds", type=int, nargs="+", default=list(defaults.scene_seeds))
    parser.add_argument("--seed", type=int, default=defaults.seed)
    args = parser.parse_args(argv)
    config = PriorEffectConfig(scene_seeds=tuple(args.scene_seeds), iterations=args.iterations,
                               optimizer=args.optimizer, lr=args.lr, noise=args.noise,
                               photometric=args.photometric, seed=args.seed)
    results = run(config)
    print(format_table(results))
    print("LSD line labels vs the scored exact line pixels: recall {recall:.2f}, precision {precision:.2f}"
          .format(**results["lsd_lines"]))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        results["command"] = shlex.join(["python", "examples/prior_effect.py",
                                         *(argv if argv is not None else sys.argv[1:])])
        (args.out / "prior_effect.json").write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
