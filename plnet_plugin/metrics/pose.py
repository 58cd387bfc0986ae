"""Relative-pose errors of the ScanNet pose protocol (PLNet, Sec. 5.5; HalleyJiang/PLNet's ``evaluate_scannet_pose.py`` at fa00755).

For pairs of relative poses T = [R | t] (ground truth and prediction):

* rotation error: arccos((tr(R_gt^T R_pred) - 1) / 2) in degrees, the argument clamped to [-1, 1];
* translation-direction error: the angle between t_gt and t_pred in degrees (0 when either is zero);
* translation error in centimetres: |t_gt - a t_pred| * 100 with the least-squares scale
  a = (t_gt . t_pred) / |t_pred|^2 applied to the prediction (PLNet's order).

Computed in float64.
"""

from __future__ import annotations

import math

import torch

from plnet_plugin.metrics._inputs import as_tensor


def relative_pose(pose_1, pose_2) -> torch.Tensor:
    """Ground-truth relative pose inv(P_2) @ P_1 from camera-to-world poses of a pair of frames.

    Args:
        pose_1: float (N, 4, 4) or (4, 4), camera-to-world pose of the first frame.
        pose_2: same shape, of the second frame.

    Returns:
        float64 (N, 4, 4), mapping points of camera 1 into camera 2.

    Example:
        >>> P2 = torch.eye(4); P2[0, 3] = 1.0
        >>> relative_pose(torch.eye(4), P2)[0, :3, 3]
        tensor([-1.,  0.,  0.], dtype=torch.float64)
    """
    pose_1, pose_2 = _as_poses(pose_1, "pose_1"), _as_poses(pose_2, "pose_2")
    return torch.linalg.solve(pose_2, pose_1)


def _as_poses(T, name: str) -> torch.Tensor:
    T = as_tensor(T, name)
    T = T.unsqueeze(0) if T.ndim == 2 else T
    if T.ndim != 3 or T.shape[-2:] not in ((4, 4), (3, 4)) or not T.is_floating_point():
        raise ValueError(f"{name} must be float (N, 4, 4) or (N, 3, 4) poses, got shape {tuple(T.shape)}, dtype {T.dtype}")
    T = T.to(torch.float64)
    if T.shape[-2] == 3:
        bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=T.dtype, device=T.device).expand(T.shape[0], 1, 4)
        T = torch.cat([T, bottom], dim=1)
    return T


def pose_errors(T_gt, T_pred) -> dict:
    """Rotation, translation-direction and scale-aligned translation errors of relative poses.

    Args:
        T_gt: ground-truth relative poses, float (N, 4, 4) / (N, 3, 4) / (4, 4), tensor or array.
        T_pred: predicted relative poses, same shape, any translation scale.

    Returns:
        Dict with per-pair float64 tensors (N,) ``rot_deg``, ``t_deg``, ``t_cm`` and the float means
        ``mean_rot_deg``, ``mean_t_deg``, ``mean_t_cm`` (plus medians ``median_*``).

    Example:
        >>> Rz = torch.eye(4); Rz[:2, :2] = torch.tensor([[0.0, -1.0], [1.0, 0.0]]); Rz[0, 3] = 0.1
        >>> T = torch.eye(4); T[0, 3] = 0.2
        >>> e = pose_errors(Rz[None], T[None])
        >>> e["rot_deg"], e["t_deg"], e["t_cm"]
        (tensor([90.], dtype=torch.float64), tensor([0.], dtype=torch.float64), tensor([0.], dtype=torch.float64))
    """
    T_gt, T_pred = _as_poses(T_gt, "T_gt"), _as_poses(T_pred, "T_pred").to(T_gt.device)
    if T_gt.shape != T_pred.shape:
        raise ValueError(f"T_gt {tuple(T_gt.shape)} and T_pred {tuple(T_pred.shape)} must have the same shape")
    R_gt, R_pred = T_gt[:, :3, :3], T_pred[:, :3, :3]
    t_gt, t_pred = T_gt[:, :3, 3], T_pred[:, :3, 3]
    cos_angle = ((R_gt.transpose(1, 2) @ R_pred).diagonal(dim1=1, dim2=2).sum(1) - 1.0) / 2.0
    rot_deg = torch.rad2deg(torch.arccos(cos_angle.clamp(-1.0, 1.0)))
    dot = (t_gt * t_pred).sum(1)
    cross = torch.linalg.vector_norm(torch.linalg.cross(t_gt, t_pred, dim=1), dim=1)
    t_deg = torch.rad2deg(torch.atan2(cross, dot))
    norm_sq = (t_pred * t_pred).sum(1)
    scale = torch.where(norm_sq > 0, dot / norm_sq.clamp_min(torch.finfo(norm_sq.dtype).tiny), 0.0)
    t_cm = torch.linalg.vector_norm(t_gt - scale[:, None] * t_pred, dim=1) * 100.0
    result: dict = {"rot_deg": rot_deg, "t_deg": t_deg, "t_cm": t_cm}
    for name in ("rot_deg", "t_deg", "t_cm"):
        values = result[name]
        result[f"mean_{name}"] = values.mean().item() if values.numel() else math.nan
        result[f"median_{name}"] = torch.quantile(values, 0.5).item() if values.numel() else math.nan
    return result
