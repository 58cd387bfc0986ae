"""PLNet in a Monodepth2-family trainer (nianticlabs/monodepth2 at b676244 and its forks).

Three calls, none of which edits the user's checkout::

    from plnet_plugin.adapters import monodepth2 as md2
    md2.apply_compat_shims()              # before importing the checkout's trainer
    from trainer import Trainer           # the user's Monodepth2 checkout, on sys.path
    trainer = Trainer(opts)
    md2.attach(trainer, dataset="synthetic", data="data/synthetic")
    trainer.train()

What :func:`attach` changes, all on the trainer *instance* (the class and the files are untouched):

- ``trainer.models["depth"]`` becomes a :class:`PlanarDisparityDecoder`: the trainer's decoder with
  a :class:`~plnet_plugin.head.PlanarHead` on the features that fed ``dispconv`` at each scale
  (through :func:`~plnet_plugin.head.wrap_depth_net`). It returns ``("disp", s)`` chosen so that the
  trainer's own ``disp_to_depth(disp, min_depth, max_depth)`` gives exactly PlanarHead's depth
  (:func:`depth_to_disp`), plus ``("coeff", s)``, ``("normal", s)``, ``("planar_depth", s)``.
  The heads' parameters join ``parameters_to_train`` and the optimiser.
- ``trainer.process_batch`` first builds the rays of each scale from ``inputs[("K", s)]`` (or takes
  ``inputs[("rays", s)]``) for the heads, then runs the trainer's own ``process_batch``.
- ``trainer.compute_losses`` runs the trainer's own, then adds :class:`~plnet_plugin.objective.PLNetPriors`
  (L_cos with weight 0.2 / 2^s, L_pc 2.0, L_lc 0.5, averaged over ``opt.scales``) to ``losses["loss"]``
  and logs each as ``losses["loss/cos"]``, ``["loss/pc"]``, ``["loss/lc"]``. L_cos replaces the
  disparity smoothness: ``opt.disparity_smoothness`` is set to 0.
- with ``dataset=...``, ``train_loader``, ``val_loader``, ``val_iter`` and ``num_total_steps`` are
  replaced by loaders over this package's datasets, yielding Monodepth2's input dict
  (:class:`Monodepth2Inputs`), and ``run_epoch`` sets the datasets' augmentation epoch.

``method="baseline"`` does only the last point: Monodepth2's own network and losses on our data.

This module imports nothing from Monodepth2; it relies on the trainer's documented attributes
(``opt``, ``models``, ``parameters_to_train``, ``model_optimizer``, ``device``, ``process_batch``,
``compute_losses``, ``run_epoch``) and on the decoder's ``convs[("upconv", s, 1)]`` /
``convs[("dispconv", s)]`` layout.
"""

from plnet_plugin.adapters.monodepth2.attach import METHODS, Attachment, attach
from plnet_plugin.adapters.monodepth2.decoder import PlanarDisparityDecoder, depth_to_disp
from plnet_plugin.adapters.monodepth2.inputs import DATASETS, LABEL_KEYS, Monodepth2Inputs
from plnet_plugin.adapters.monodepth2.shims import SHIMS, apply_compat_shims

__all__ = [
    "DATASETS",
    "LABEL_KEYS",
    "METHODS",
    "SHIMS",
    "Attachment",
    "Monodepth2Inputs",
    "PlanarDisparityDecoder",
    "apply_compat_shims",
    "attach",
    "depth_to_disp",
]
