"""Backpropagate a loss whose consistency terms may not lower the predicted depth's spread.

L_pc and L_lc are zero on any plane, the fronto-parallel one included. In the depth network's
weight space, their gradient points mostly along the gradient of the depth's spread (the weights
that scale every deviation of the log depth from its mean), although on the depth map itself
the two gradients are nearly orthogonal: a network lowers the terms most cheaply by predicting
less depth range everywhere (measured in docs/self_supervised.md, section 5). The projection
here removes that part from the consistency terms' weight gradient, one-sidedly, as a projected
gradient step does (PCGrad, Yu et al., NeurIPS 2020, projects one task's gradient off another's
in the same way): where a step down the terms would lower the spread, their gradient loses its
component along the spread's gradient, so the step leaves the spread unchanged to first order;
where it would raise the spread, the gradient is kept. The other terms (the photometric loss,
the smoothness term, L_pose) are backpropagated unchanged.

Example:
    >>> import torch
    >>> w = torch.tensor([1.0, 0.5], requires_grad=True)
    >>> depth = torch.exp(w[0] * torch.tensor([-1.0, 1.0, 0.0, 0.0]) + w[1] * torch.tensor([0.0, 0.0, -1.0, 1.0]))
    >>> depth = depth.view(1, 1, 2, 2)
    >>> consistency = depth_spread(depth)          # a term that only a squeeze lowers
    >>> _ = backward_keeping_spread(consistency, consistency, depth, [w])
    >>> float(w.grad.abs().max()) < 1e-6           # nothing of it is left
    True
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch

#: the loss terms (as the PLNet adapter names them) whose gradient ``keep_depth_spread`` projects
CONSISTENCY_TERMS = ("L_pc", "L_lc")


def depth_spread(depth: torch.Tensor) -> torch.Tensor:
    """Mean over images of the standard deviation of log depth: depth (B, 1, H, W) -> scalar."""
    log_depth = depth.clamp_min(1e-7).log()
    centred = log_depth - log_depth.mean(dim=(1, 2, 3), keepdim=True)
    return centred.square().mean(dim=(1, 2, 3)).sqrt().mean()


def depth_contrast_to(depth: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    """Mean over images of the least-squares slope of log ``depth`` against log ``reference``
    (both (B, 1, H, W)): cov / var per image, 1 where ``depth`` keeps the reference's range."""
    log_depth, log_reference = (d.clamp_min(1e-7).log() for d in (depth, reference))
    centred = log_depth - log_depth.mean(dim=(1, 2, 3), keepdim=True)
    centred_reference = log_reference - log_reference.mean(dim=(1, 2, 3), keepdim=True)
    slope = (centred * centred_reference).mean(dim=(1, 2, 3)) / centred_reference.square().mean(dim=(1, 2, 3))
    return slope.mean()


def backward_keeping_spread(
    total: torch.Tensor,
    consistency: torch.Tensor,
    depth: torch.Tensor,
    params: Sequence[torch.Tensor],
    scale: Callable[[torch.Tensor], torch.Tensor] = lambda loss: loss,
    reference: torch.Tensor | None = None,
) -> torch.Tensor:
    """Accumulate into ``params``' ``.grad`` the gradient of ``total`` with the part of
    ``consistency``'s gradient that lowers :func:`depth_spread` of ``depth`` projected out (with
    ``reference``, :func:`depth_contrast_to` that reference instead).

    Args:
        total: scalar loss, ``consistency`` included.
        consistency: scalar, the part of ``total`` to project (e.g. the weighted L_pc + L_lc).
        depth: (B, 1, H, W) predicted depth, in the graph of ``params``.
        params: the depth network's parameters; ``consistency`` and ``depth`` depend on no others.
        scale: applied to each loss before it is differentiated (a ``GradScaler``'s ``scale``).
        reference: (B, 1, H, W) depth of a frozen network on the same images (without gradient),
            e.g. the start of a fine-tuning; the measure kept is then the slope of ``depth``'s
            log against the reference's, which a spread made of structure the reference does not
            have cannot keep up.

    Returns:
        Scalar tensor (no host sync): the fraction of the consistency gradient's squared norm that
        was removed (0 where a step down the terms does not lower the spread).
    """
    params = [p for p in params if p.requires_grad]
    consistency_grads = torch.autograd.grad(scale(consistency), params, retain_graph=True, allow_unused=True)
    kept = depth_spread(depth) if reference is None else depth_contrast_to(depth, reference.detach())
    spread_grads = torch.autograd.grad(kept, params, retain_graph=True, allow_unused=True)
    pairs = [(p, g, torch.zeros_like(g) if s is None else s)
             for p, g, s in zip(params, consistency_grads, spread_grads) if g is not None]
    removed = torch.zeros((), device=depth.device)
    if pairs:
        along = sum((g * s).sum() for _, g, s in pairs)
        norm2 = sum(s.square().sum() for _, _, s in pairs)
        squared = sum(g.square().sum() for _, g, _ in pairs)
        factor = torch.where(along > 0, along / norm2.clamp_min(1e-30), torch.zeros_like(along))
        pairs = [(p, g - factor * s, s) for p, g, s in pairs]
        removed = factor * along / squared.clamp_min(1e-30)
    scale(total - consistency).backward()
    with torch.no_grad():
        for p, g, _ in pairs:
            if p.grad is None:
                p.grad = g.clone()
            else:
                p.grad.add_(g)
    return removed
