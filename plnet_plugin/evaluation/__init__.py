"""Evaluation: score a depth network on a test set, and the ``plnet eval``/``predict``/``export`` commands.

- :mod:`~plnet_plugin.evaluation.protocol`: the protocols (:class:`EvalProtocol`, :data:`PROTOCOLS`);
- :mod:`~plnet_plugin.evaluation.inference`: :func:`predict_depth` on images of any size;
- :mod:`~plnet_plugin.evaluation.labels`: the pseudo and exact instance sources;
- :mod:`~plnet_plugin.evaluation.loop`: :func:`evaluate_model`, the evaluation loop;
- :mod:`~plnet_plugin.evaluation.pose`: the pose network's relative-pose errors;
- :mod:`~plnet_plugin.evaluation.test_sets`: the test set of a ``--dataset`` choice;
- :mod:`~plnet_plugin.evaluation.writing` and :mod:`~plnet_plugin.evaluation.report`: files,
  Markdown reports and figures.

Public names are imported lazily: ``from plnet_plugin.evaluation import evaluate_model``.
"""

from __future__ import annotations

from plnet_plugin.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "EvalProtocol": "plnet_plugin.evaluation.protocol",
    "PROTOCOLS": "plnet_plugin.evaluation.protocol",
    "predict_depth": "plnet_plugin.evaluation.inference",
    "exact_line_support": "plnet_plugin.evaluation.labels",
    "evaluate_model": "plnet_plugin.evaluation.loop",
    "evaluate_pose": "plnet_plugin.evaluation.pose",
    "load_pose_net": "plnet_plugin.evaluation.pose",
    "build_test_dataset": "plnet_plugin.evaluation.test_sets",
    "write_evaluation": "plnet_plugin.evaluation.writing",
    "write_pose_evaluation": "plnet_plugin.evaluation.writing",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
