"""Direct photometric alignment: refine camera motions by Gauss-Newton on the image residual.

Given a target image, its depth and a source image, the motion T_{t->s} that makes the warped
source match the target minimises the photometric residual r(u) = I_s(pi(K T D(u) K^-1 u)) - I_t(u).
:func:`refine_motion` minimises it over the six motion parameters, coarse to fine on an image
pyramid, with damped Gauss-Newton steps (Levenberg-Marquardt), Huber weights (iteratively
reweighted least squares) and a step accepted only where it lowers the robust cost on the pixels
in view under both motions (so moving pixels out of the image never pays). This is
the direct visual odometry of Wang et al., "Learning Depth from Monocular Videos using Direct
Methods" (CVPR 2018, Sec. 3.3), used there, as here, to give the depth network a camera motion
that fits the current depth from the first step on instead of one that a pose network from
scratch has yet to learn. The pose network's motion is the first guess, and the network learns
to predict the refined motion (:func:`motion_distillation`), so its guesses improve as it trains.

The Jacobian is analytic, as in dense visual odometry (Kerl, Sturm and Cremers, "Robust
Odometry Estimation for RGB-D Cameras", ICRA 2013; Engel, Schoeps and Cremers, LSD-SLAM, ECCV
2014): an image gradient times the derivative of the projection with respect to the six motion
parameters. The gradient is the mean of the source's, sampled at the warped pixel together with
the image, and the target's at the pixel, the efficient second-order minimisation of Benhimane
and Malis ("Real-time image-based tracking of planes using efficient second-order
minimization", IROS 2004); both are central differences of the blurred pyramid level. One warp
per iteration evaluates the residual, the Jacobian and the cost of the step it proposes (an
accepted step's warp is the next iteration's linearisation point). Everything is batched over
the pairs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
import torch.nn.functional as F

from plnet_plugin.baseline.view_synthesis import transformation_from_parameters
from plnet_plugin.geometry import backproject, pixel_rays, scale_intrinsics

#: the grey-level residual that a pixel warped out of the source image counts as when the first
#: guess is chosen: far above the 0.01-0.03 of a matched pixel, so a guess that moves the view
#: away loses to the identity
_OUTSIDE_RESIDUAL = 0.1
#: about how many pixels of a pair the robust scale of the residuals is estimated from (a regular
#: subsample of the finer levels: the median of a few thousand residuals is as good a scale)
_SCALE_PIXELS = 4096
#: ITU-R BT.601 luma weights
_LUMA = (0.299, 0.587, 0.114)


class Alignment(NamedTuple):
    """What :func:`refine_motion` returns; every field is detached and on the inputs' device.

    Attributes:
        motion: (B, S, 4, 4) refined target-to-source motions, in the dtype of ``T_init``.
        accepted: (B, S) int64, the Levenberg-Marquardt steps each pair accepted over all levels
            (0: the pair kept its starting motion, the first guess or the identity).
        failed: (B, S) bool, pairs for which some iteration could not be solved: no pixel of the
            target in view with a finite residual and gradient, or a singular or non-finite
            normal system. Such an iteration leaves the pair's motion as it was.
    """

    motion: torch.Tensor
    accepted: torch.Tensor
    failed: torch.Tensor


class _Linearisation(NamedTuple):
    """The pairs at one motion: residuals r (N, P) (zero where not ``valid``), the mask (N, P) of
    pixels in view with a finite residual and gradient, the Huber threshold (N, 1) of the
    residuals, and the weighted normal equations J^T W J (N, 6, 6) and J^T W r (N, 6)."""

    r: torch.Tensor
    valid: torch.Tensor
    delta: torch.Tensor
    JtWJ: torch.Tensor
    JtWr: torch.Tensor


def _gray(image: torch.Tensor) -> torch.Tensor:
    weights = torch.tensor(_LUMA, dtype=image.dtype, device=image.device).view(1, 3, 1, 1)
    return (image * weights).sum(dim=1, keepdim=True)


def _level(image: torch.Tensor, size: tuple[int, int], sigma: float) -> torch.Tensor:
    """A pyramid level (N, 1, h, w) of grey images (N, 1, H, W): area-downsampled to ``size``, then
    blurred by a Gaussian of std ``sigma`` pixels (radius 3 sigma, replicated border; 0: none),
    separably, as weighted sums of shifted copies (a single-channel convolution costs more)."""
    out = F.interpolate(image, size, mode="area") if tuple(image.shape[-2:]) != size else image
    if sigma <= 0:
        return out
    radius = int(3 * sigma)
    kernel = [math.exp(-0.5 * (i / sigma) ** 2) for i in range(-radius, radius + 1)]
    weights = [k / sum(kernel) for k in kernel]
    h, w = size
    padded = F.pad(out, (radius, radius, radius, radius), mode="replicate")
    rows = sum(weight * padded[..., i : i + w] for i, weight in enumerate(weights))
    return sum(weight * rows[..., i : i + h, :] for i, weight in enumerate(weights))


def _linearise(target: torch.Tensor, source: torch.Tensor, points: torch.Tensor, usable: torch.Tensor,
               T: torch.Tensor, K: torch.Tensor, size: tuple[int, int]) -> _Linearisation:
    """Residuals and normal equations (analytic Jacobians, Huber weights) of the pairs under
    motions T (N, 4, 4).

    ``target`` (N, 3, P) is the target's grey level and its x and y gradients, ``source``
    (N, 3, h, w) the same of the source, ``points`` (N, 3, P) the target's back-projected pixels,
    zero where ``usable`` (N, P) (a positive depth and a finite target) is false, and K (N, 3, 3)
    the level's intrinsics (no skew). With X = T X_t, the left perturbation exp(xi) T moves X by
    w x X + v, so dr/d(w, v) = (X x g, g) with g = (dpi/dX)^T G, dpi/dX = [[fx/Z, 0, -fx X/Z^2],
    [0, fy/Z, -fy Y/Z^2]] and G the mean of the source's gradient at pi(X) and the target's. The
    Huber weights enter J as their square roots.
    """
    h, w = size
    N = target.shape[0]
    X = torch.baddbmm(T[:, :3, 3:], T[:, :3, :3], points)
    x, y, z = X.unbind(dim=1)
    inverse_z = 1.0 / z.clamp_min(1e-7)
    # normalised sampling coordinates (align_corners: -1 and 1 are the outer pixel centres), (N, 2, P)
    to_grid = K[:, :2] * X.new_tensor([2.0 / max(w - 1, 1), 2.0 / max(h - 1, 1)])[:, None]
    grid = to_grid @ X * inverse_z[:, None] - 1.0
    finite_grid = torch.where(torch.isfinite(grid), grid, -2.0).transpose(1, 2).reshape(N, h, w, 2)
    sampled = F.grid_sample(source, finite_grid, mode="bilinear", padding_mode="border", align_corners=True).flatten(2)
    valid = (grid.abs().amax(dim=1) <= 1.0) & (z > 0) & usable & torch.isfinite(sampled.sum(dim=1))
    r = torch.where(valid, sampled[:, 0] - target[:, 0], 0.0)
    delta = _huber_threshold(r, valid)
    root_weight = torch.where(valid, torch.clamp(delta / r.abs().clamp_min(1e-12), max=1.0).sqrt(), 0.0)
    scale = (0.5 * inverse_z * root_weight)[:, None]
    focal = K[:, [0, 1], [0, 1]][..., None]  # (N, 2, 1): fx, fy
    gx, gy = torch.where(valid[:, None], (sampled[:, 1:] + target[:, 1:]) * focal * scale, 0.0).unbind(dim=1)
    gz = -(gx * x + gy * y) * inverse_z
    J = torch.stack([y * gz - z * gy, z * gx - x * gz, x * gy - y * gx, gx, gy, gz], dim=1)  # (X x g, g), (N, 6, P)
    Jt = J.transpose(1, 2)
    return _Linearisation(r, valid, delta, J @ Jt, ((r * root_weight)[:, None] @ Jt)[:, 0])


def _with_gradient(image: torch.Tensor) -> torch.Tensor:
    """(N, 3, h, w): a grey image (N, 1, h, w) and its central-difference x and y gradients
    (replicated border, so one-sided halves at the edges)."""
    padded = F.pad(image, (1, 1, 1, 1), mode="replicate")
    dx = 0.5 * (padded[..., 1:-1, 2:] - padded[..., 1:-1, :-2])
    dy = 0.5 * (padded[..., 2:, 1:-1] - padded[..., :-2, 1:-1])
    return torch.cat([image, dx, dy], dim=1)


def _huber_threshold(r: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """(N, 1) Huber threshold of residuals (N, P): 1.345 robust standard deviations (1.4826 x the
    median absolute residual of the pixels in view, taken over every k-th pixel with
    k = max(1, P // _SCALE_PIXELS))."""
    stride = max(1, r.shape[1] // _SCALE_PIXELS)
    masked = torch.where(valid[:, ::stride], r[:, ::stride].abs(), float("nan"))
    return (1.345 * 1.4826 * masked.nanmedian(dim=1, keepdim=True).values).nan_to_num(1e-4).clamp_min(1e-4)


def _robust_cost(r: torch.Tensor, valid: torch.Tensor, delta: torch.Tensor, outside: float) -> torch.Tensor:
    """(N,) Huber cost over all P pixels, a pixel not in ``valid`` counting as the residual ``outside``."""
    r = torch.where(valid, r.abs(), outside)
    inlier = torch.minimum(r, delta)
    return (inlier * (r - 0.5 * inlier)).sum(dim=1)  # r^2 / 2 up to delta, then linear


def _keep(better: torch.Tensor, new: _Linearisation, old: _Linearisation) -> _Linearisation:
    return _Linearisation(*(torch.where(better.view(-1, *[1] * (a.ndim - 1)), a, b) for a, b in zip(new, old)))


def refine_motion(
    target: torch.Tensor,
    sources: torch.Tensor,
    depth: torch.Tensor,
    T_init: torch.Tensor,
    K: torch.Tensor,
    levels: Sequence[int] = (4, 2, 1),
    iterations: int = 5,
    damping: float = 1e-3,
    blur_sigma: float = 1.0,
) -> Alignment:
    """Refine target-to-source motions by direct photometric alignment (no gradient).

    Every source of every target is aligned at once. Each update left-multiplies the motion,
    T <- exp(xi) T with xi = (axis-angle, translation), and is solved from
    (J^T W J + damping * diag(J^T W J)) xi = -J^T W r on the grey-level residual at each pyramid
    level (images area-downsampled, depth bilinearly), with the analytic Jacobian J (module
    docstring). Pixels out of view, with a non-positive or non-finite depth, or with a
    non-finite residual or gradient (e.g. NaN image values) take no part. Pairs whose step would
    raise their cost keep their motion and get ten times the damping.

    Args:
        target: (B, 3, H, W) target images in [0, 1].
        sources: (B, S, 3, H, W) source images, S per target.
        depth: (B, 1, H, W) target depth, in the length unit of the translation.
        T_init: (B, S, 4, 4) initial target-to-source motions (X_s = T X_t), e.g. a pose
            network's. Each pair starts from whichever of it and the identity (no motion) has the
            lower residual at the coarsest level, so a guess that is far off costs nothing.
        K: (B, 3, 3) intrinsics in pixels at (H, W).
        levels: downsampling factors, coarse to fine (default 1/4, 1/2, full resolution).
        iterations: Gauss-Newton iterations per level (0 returns ``T_init``).
        damping: initial Levenberg-Marquardt damping.
        blur_sigma: std in pixels of each level of the Gaussian blur applied to both images
            (0: none). Rendered and indoor images are mostly flat colour, whose gradient is
            nonzero only at edges; the blur spreads it and widens the basin of convergence.

    Returns:
        :class:`Alignment`: the refined motions (B, S, 4, 4) and, per pair, the steps accepted
        and whether an iteration failed.

    Example:
        >>> from plnet_plugin.baseline.view_synthesis import warp_source
        >>> yy, xx = torch.meshgrid(torch.arange(32.0), torch.arange(48.0), indexing="ij")
        >>> image = (0.5 + 0.25 * torch.sin(xx / 3) * torch.cos(yy / 4)).expand(1, 3, 32, 48)
        >>> K = torch.tensor([[[40.0, 0, 23.5], [0, 40.0, 15.5], [0, 0, 1]]])
        >>> shift = transformation_from_parameters(torch.zeros(1, 3), torch.tensor([[0.05, 0.0, 0.0]]))
        >>> source, _ = warp_source(image, torch.ones(1, 1, 32, 48), torch.linalg.inv(shift), K)
        >>> out = refine_motion(image, source[:, None], torch.ones(1, 1, 32, 48), torch.eye(4)[None, None], K,
        ...                     levels=(2, 1))
        >>> round(out.motion[0, 0, 0, 3].item(), 3), bool(out.failed[0, 0])
        (0.05, False)
    """
    B, S = sources.shape[:2] if sources.ndim == 5 else (target.shape[0], 0)
    if not (sources.ndim == 5 and sources.shape[2:] == target.shape[1:] and target.ndim == 4
            and depth.shape == (B, 1, *target.shape[-2:]) and T_init.shape == (B, S, 4, 4) and K.shape == (B, 3, 3)):
        raise ValueError(
            f"expected target (B,3,H,W), sources (B,S,3,H,W), depth (B,1,H,W), T_init (B,S,4,4), K (B,3,3); got "
            f"{tuple(target.shape)}, {tuple(sources.shape)}, {tuple(depth.shape)}, {tuple(T_init.shape)}, "
            f"{tuple(K.shape)}"
        )
    if iterations < 0 or damping <= 0 or blur_sigma < 0 or any(int(f) < 1 for f in levels):
        raise ValueError(f"iterations must be >= 0, damping > 0, blur_sigma >= 0 and levels >= 1, got "
                         f"{iterations}, {damping}, {blur_sigma}, {levels}")
    N = B * S
    with torch.no_grad():
        T = T_init.detach().float().reshape(N, 4, 4).clone()
        accepted = torch.zeros(N, dtype=torch.int64, device=T.device)
        failed = torch.zeros(N, dtype=torch.bool, device=T.device)
        if iterations == 0:
            return Alignment(T.view(B, S, 4, 4).to(T_init.dtype), accepted.view(B, S), failed.view(B, S))
        gray_t = _gray(target.detach().float())
        gray_s = _gray(sources.detach().float().flatten(0, 1))
        depth, K = depth.detach().float().repeat_interleave(S, 0), K.detach().float().repeat_interleave(S, 0)
        H, W = depth.shape[-2:]
        identity = torch.eye(4, dtype=T.dtype, device=T.device).expand(N, 4, 4)
        for factor in levels:
            h, w = max(H // int(factor), 1), max(W // int(factor), 1)
            t_l = _with_gradient(_level(gray_t, (h, w), blur_sigma)).flatten(2).repeat_interleave(S, 0)  # (N, 3, P)
            s_l = _with_gradient(_level(gray_s, (h, w), blur_sigma))  # (N, 3, h, w)
            d_l = F.interpolate(depth, (h, w), mode="bilinear", align_corners=False) if (h, w) != (H, W) else depth
            K_l = scale_intrinsics(K, w / W, h / H)
            usable = (d_l > 0).flatten(1) & torch.isfinite(t_l).all(dim=1)  # d > 0 is False for NaN too
            points = backproject(torch.where(d_l > 0, d_l, 0.0), pixel_rays(K_l, h, w)).flatten(2)
            lin = _linearise(t_l, s_l, points, usable, T, K_l, (h, w))
            if factor == levels[0]:
                rest = _linearise(t_l, s_l, points, usable, identity, K_l, (h, w))
                at_rest = _robust_cost(rest.r, rest.valid, rest.delta, _OUTSIDE_RESIDUAL)
                start = at_rest <= _robust_cost(lin.r, lin.valid, rest.delta, _OUTSIDE_RESIDUAL)
                T = torch.where(start[:, None, None], identity, T)
                lin = _keep(start, rest, lin)
            lam = torch.full((N,), float(damping), dtype=T.dtype, device=T.device)
            for _ in range(iterations):
                diag = torch.diagonal(lin.JtWJ, dim1=1, dim2=2).clamp_min(1e-9)
                step, info = torch.linalg.solve_ex(lin.JtWJ + torch.diag_embed(lam[:, None] * diag), -lin.JtWr)
                solved = (info == 0) & torch.isfinite(step).all(dim=1) & lin.valid.any(dim=1)
                step = torch.where(solved[:, None], step, 0.0)
                T_new = transformation_from_parameters(step[:, :3].contiguous(), step[:, 3:].contiguous()) @ T
                new = _linearise(t_l, s_l, points, usable, T_new, K_l, (h, w))
                both = lin.valid & new.valid  # compared on the pixels in view under both motions
                lower = _robust_cost(new.r, both, lin.delta, 0.0) < _robust_cost(lin.r, both, lin.delta, 0.0)
                better = solved & lower
                T = torch.where(better[:, None, None], T_new, T)
                lin = _keep(better, new, lin)
                lam = torch.where(better, lam * 0.5, lam * 10.0)
                accepted += better
                failed |= ~solved
        return Alignment(T.view(B, S, 4, 4).to(T_init.dtype), accepted.view(B, S), failed.view(B, S))


def motion_distillation(predicted: torch.Tensor, refined: torch.Tensor, translation_scale: float) -> torch.Tensor:
    """L_pose: how far the pose network's motions are from the refined ones, which it learns to predict.

    The mean absolute difference of the rotation matrices over 0.01 (about the axis-angle
    difference in the decoder's raw rotation units) plus that of the translations over
    ``translation_scale`` (raw translation units), so both parts weigh as the decoder's outputs
    do. ``refined`` is a target: no gradient reaches it.

    Args:
        predicted: (..., 4, 4) the pose network's motions.
        refined: (..., 4, 4) the same motions after :func:`refine_motion`.
        translation_scale: the pose decoder's translation per unit of raw output.

    Returns:
        Scalar tensor.

    Example:
        >>> T = torch.eye(4)[None]
        >>> float(motion_distillation(T, T, 0.1))
        0.0
    """
    refined = refined.detach()
    rotation = (predicted[..., :3, :3] - refined[..., :3, :3]).abs().mean() / 0.01
    return rotation + (predicted[..., :3, 3] - refined[..., :3, 3]).abs().mean() / translation_scale
