"""Evaluation metrics: depth accuracy, flatness / straightness (PLNet Tab. 2) and relative pose.

>>> import torch
>>> from plnet_plugin import metrics
>>> gt = torch.full((4, 4), 2.0)
>>> metrics.depth_metrics(gt * 5, gt)["a1"]
1.0
"""

from plnet_plugin.metrics.depth import (
    DEPTH_METRIC_NAMES,
    DepthMetricAccumulator,
    depth_errors_per_image,
    depth_metrics,
    resize_depth,
)
from plnet_plugin.metrics.pose import pose_errors, relative_pose
from plnet_plugin.metrics.structure import (
    MIN_POINTS,
    STRUCTURE_SUMS,
    StructureMetricAccumulator,
    structure_metrics,
    structure_statistics,
    summarize_structure,
)

__all__ = [
    "DEPTH_METRIC_NAMES",
    "MIN_POINTS",
    "STRUCTURE_SUMS",
    "DepthMetricAccumulator",
    "StructureMetricAccumulator",
    "depth_errors_per_image",
    "depth_metrics",
    "pose_errors",
    "relative_pose",
    "resize_depth",
    "structure_metrics",
    "structure_statistics",
    "summarize_structure",
]
