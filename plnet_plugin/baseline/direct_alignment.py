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

Everything is batched over the pairs; the Jacobian is taken by forward differences, one warp of
each pair per motion parameter, so the cost per iteration is seven low-resolution warps.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from kornia.filters import gaussian_blur2d

from plnet_plugin.baseline.view_synthesis import transformation_from_parameters, warp_source
from plnet_plugin.geometry import scale_intrinsics

#: forward-difference step of the six motion parameters (radians, depth units)
_FD_STEP = 1e-3
#: the grey-level residual that a pixel warped out of the source image counts as when the first
#: guess is chosen: far above the 0.01-0.03 of a matched pixel, so a guess that moves the view
#: away loses to the identity
_OUTSIDE_RESIDUAL = 0.1
#: ITU-R BT.601 luma weights
_LUMA = (0.299, 0.587, 0.114)


def _gray(image: torch.Tensor) -> torch.Tensor:
    weights = torch.tensor(_LUMA, dtype=image.dtype, device=image.device).view(1, 3, 1, 1)
    return (image * weights).sum(dim=1, keepdim=True)


def _repeat(x: torch.Tensor, n: int) -> torch.Tensor:
    return x.repeat(n, *([1] * (x.ndim - 1)))


def _residuals(
    target: torch.Tensor, source: torch.Tensor, depth: torch.Tensor, T: torch.Tensor, K: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Residuals (N, P) of the pairs under motions T (N, 4, 4), and the mask (N, P) of pixels that
    land inside the source image with positive depth."""
    warped, pixels = warp_source(source, depth, T, K)
    H, W = depth.shape[-2:]
    inside = (pixels[:, 0] >= 0) & (pixels[:, 0] <= W - 1) & (pixels[:, 1] >= 0) & (pixels[:, 1] <= H - 1)
    return (warped - target).flatten(1), (inside & (depth[:, 0] > 0)).flatten(1)


def _level(image: torch.Tensor, size: tuple[int, int], sigma: float) -> torch.Tensor:
    out = F.interpolate(image, size, mode="area") if tuple(image.shape[-2:]) != size else image
    if sigma <= 0:
        return out
    kernel = 2 * int(3 * sigma) + 1
    return gaussian_blur2d(out, (kernel, kernel), (sigma, sigma), border_type="replicate")


def _huber_threshold(r: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """(N, 1) Huber threshold of residuals (N, P): 1.345 robust standard deviations (1.4826 x the
    median absolute residual of the pixels in view)."""
    masked = torch.where(valid, r.abs(), torch.full_like(r, float("nan")))
    return (1.345 * 1.4826 * masked.nanmedian(dim=1, keepdim=True).values).nan_to_num(1e-4).clamp_min(1e-4)


def _robust_cost(r: torch.Tensor, valid: torch.Tensor, delta: torch.Tensor, outside: float) -> torch.Tensor:
    """(N,) Huber cost over all P pixels, a pixel not in ``valid`` counting as the residual ``outside``."""
    r = torch.where(valid, r.abs(), torch.full_like(r, outside))
    return torch.where(r <= delta, 0.5 * r * r, delta * (r - 0.5 * delta)).sum(dim=1)


def _twist_transforms(twist: torch.Tensor) -> torch.Tensor:
    return transformation_from_parameters(twist[:, :3].contiguous(), twist[:, 3:].contiguous())


def refine_motion(
    target: torch.Tensor,
    source: torch.Tensor,
    depth: torch.Tensor,
    T_init: torch.Tensor,
    K: torch.Tensor,
    levels: Sequence[int] = (4, 2, 1),
    iterations: int = 5,
    damping: float = 1e-3,
    blur_sigma: float = 1.0,
) -> torch.Tensor:
    """Refine target-to-source motions by direct photometric alignment (no gradient).

    Each update left-multiplies the motion, T <- exp(xi) T with xi = (axis-angle, translation),
    and is solved from (J^T W J + damping * diag(J^T W J)) xi = -J^T W r on the grey-level residual
    at each pyramid level (images area-downsampled, depth bilinearly). Pairs whose step would
    raise their cost keep their motion and get ten times the damping.

    Args:
        target: (N, 3, H, W) target images in [0, 1].
        source: (N, 3, H, W) source images.
        depth: (N, 1, H, W) target depth, in the length unit of the translation.
        T_init: (N, 4, 4) initial target-to-source motions (X_s = T X_t), e.g. a pose network's.
            Each pair starts from whichever of it and the identity (no motion) has the lower
            residual at the coarsest level, so a guess that is far off costs nothing.
        K: (N, 3, 3) intrinsics in pixels at (H, W).
        levels: downsampling factors, coarse to fine (default 1/4, 1/2, full resolution).
        iterations: Gauss-Newton iterations per level (0 returns ``T_init``).
        damping: initial Levenberg-Marquardt damping.
        blur_sigma: std in pixels of each level of the Gaussian blur applied to both images
            (0: none). Rendered and indoor images are mostly flat colour, whose gradient is
            nonzero only at edges; the blur spreads it and widens the basin of convergence.

    Returns:
        (N, 4, 4) refined motions, float32 like the inputs, detached.

    Example:
        >>> yy, xx = torch.meshgrid(torch.arange(32.0), torch.arange(48.0), indexing="ij")
        >>> image = (0.5 + 0.25 * torch.sin(xx / 3) * torch.cos(yy / 4)).expand(1, 3, 32, 48)
        >>> K = torch.tensor([[[40.0, 0, 23.5], [0, 40.0, 15.5], [0, 0, 1]]])
        >>> shift = transformation_from_parameters(torch.zeros(1, 3), torch.tensor([[0.05, 0.0, 0.0]]))
        >>> source, _ = warp_source(image, torch.ones(1, 1, 32, 48), torch.linalg.inv(shift), K)
        >>> T = refine_motion(image, source, torch.ones(1, 1, 32, 48), torch.eye(4)[None], K, levels=(2, 1))
        >>> round(T[0, 0, 3].item(), 3)
        0.05
    """
    N = target.shape[0]
    if not (source.shape == target.shape and depth.shape == (N, 1, *target.shape[-2:])
            and T_init.shape == (N, 4, 4) and K.shape == (N, 3, 3)):
        raise ValueError(
            f"expected target/source (N,3,H,W), depth (N,1,H,W), T_init (N,4,4), K (N,3,3); got "
            f"{tuple(target.shape)}, {tuple(source.shape)}, {tuple(depth.shape)}, {tuple(T_init.shape)}, {tuple(K.shape)}"
        )
    if iterations < 0 or damping <= 0 or blur_sigma < 0 or any(int(f) < 1 for f in levels):
        raise ValueError(f"iterations must be >= 0, damping > 0, blur_sigma >= 0 and levels >= 1, got "
                         f"{iterations}, {damping}, {blur_sigma}, {levels}")
    with torch.no_grad():
        T = T_init.detach().float().clone()
        if iterations == 0:
            return T
        gray_t, gray_s = _gray(target.detach().float()), _gray(source.detach().float())
        depth, K = depth.detach().float(), K.detach().float()
        H, W = depth.shape[-2:]
        basis = _FD_STEP * torch.eye(6, dtype=T.dtype, device=T.device)
        perturb = _twist_transforms(basis)  # (6, 4, 4)
        for factor in levels:
            h, w = max(H // int(factor), 1), max(W // int(factor), 1)
            t_l, s_l = _level(gray_t, (h, w), blur_sigma), _level(gray_s, (h, w), blur_sigma)
            d_l = F.interpolate(depth, (h, w), mode="bilinear", align_corners=False) if (h, w) != (H, W) else depth
            K_l = scale_intrinsics(K, w / W, h / H)
            if factor == levels[0]:
                identity = torch.eye(4, dtype=T.dtype, device=T.device).expand(N, 4, 4)
                r, valid = _residuals(_repeat(t_l, 2), _repeat(s_l, 2), _repeat(d_l, 2), torch.cat([T, identity]),
                                      _repeat(K_l, 2))
                delta = _huber_threshold(r[N:], valid[N:]).repeat(2, 1)
                cost = _robust_cost(r, valid, delta, _OUTSIDE_RESIDUAL).view(2, N)
                T = torch.where((cost[1] <= cost[0])[:, None, None], identity, T)
            lam = torch.full((N,), float(damping), dtype=T.dtype, device=T.device)
            # the level's pairs repeated for the base motion and the six perturbed ones (7 blocks of N)
            t_7, s_7, d_7, K_7 = (_repeat(x, 7) for x in (t_l, s_l, d_l, K_l))
            for _ in range(iterations):
                moved = torch.cat([T, (perturb[:, None] @ T[None]).flatten(0, 1)])
                r, valid = _residuals(t_7, s_7, d_7, moved, K_7)
                r, valid = r.view(7, N, -1), valid.view(7, N, -1)
                r0, mask = r[0], valid.all(dim=0)
                J = ((r[1:] - r0) / _FD_STEP).permute(1, 2, 0)  # (N, P, 6)
                delta = _huber_threshold(r0, valid[0])
                weight = mask * torch.clamp(delta / r0.abs().clamp_min(1e-12), max=1.0)
                JtW = J.transpose(1, 2) * weight[:, None]
                Hm = JtW @ J
                g = (JtW @ r0.unsqueeze(-1)).squeeze(-1)
                diag = torch.diagonal(Hm, dim1=1, dim2=2).clamp_min(1e-9)
                step = -torch.linalg.solve(Hm + torch.diag_embed(lam[:, None] * diag), g)
                T_new = _twist_transforms(step) @ T
                r_new, valid_new = _residuals(t_l, s_l, d_l, T_new, K_l)
                both = valid[0] & valid_new  # compared on the pixels in view under both motions
                better = (_robust_cost(r_new, both, delta, 0.0) < _robust_cost(r0, both, delta, 0.0)) \
                    & torch.isfinite(step).all(dim=1)
                T = torch.where(better[:, None, None], T_new, T)
                lam = torch.where(better, lam * 0.5, lam * 10.0)
        return T


def refine_poses(
    target: torch.Tensor, sources: torch.Tensor, depth: torch.Tensor, poses: torch.Tensor, K: torch.Tensor,
    iterations: int,
) -> torch.Tensor:
    """The trainer's form of :func:`refine_motion`: every source of every sample at once.

    Args:
        target: (B, 3, H, W); sources: (B, S, 3, H, W); depth: (B, 1, H, W) target depth;
        poses: (B, S, 4, 4) first guesses (the pose network's motions); K: (B, 3, 3);
        iterations: Gauss-Newton iterations per level.

    Returns:
        (B, S, 4, 4) refined motions, detached, in the dtype of ``poses``.
    """
    B, S = poses.shape[:2]
    return refine_motion(
        target.repeat_interleave(S, 0), sources.flatten(0, 1), depth.repeat_interleave(S, 0),
        poses.flatten(0, 1), K.repeat_interleave(S, 0), iterations=iterations,
    ).view(B, S, 4, 4).to(poses.dtype)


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
