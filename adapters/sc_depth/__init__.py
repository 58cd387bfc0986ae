"""PLNet in SC-Depth (JiawangBian/sc_depth_pl at bf45d4d): v1, v2 and v3 as PyTorch Lightning modules.

Five lines, none of which edits the user's checkout (on ``sys.path``)::

    from plnet_plugin.adapters import sc_depth as scd
    scd.apply_compat_shims()                       # before importing the checkout's modules
    from SC_Depth import SC_Depth                  # or SC_DepthV2, SC_DepthV3
    from config import get_opts
    system = scd.with_priors(SC_Depth, method="priors")(get_opts())   # "plnet": + PlanarHead + L_cos
    dm = scd.DataModule(dataset="synthetic", data="data/synthetic", height=256, width=320, batch_size=4)
    pl.Trainer(accelerator="auto", max_epochs=20).fit(system, dm)

- :func:`apply_compat_shims` (``shims.py``): what the checkout needs from current torchvision,
  torch and Lightning 2 (``model_urls``, ``validation_epoch_end``, a CSV logger that takes images,
  its options namespace in ``weights_only`` checkpoints); :func:`remove_compat_shims` or the
  context manager :func:`compat_shims` undo them. :func:`offline_imagenet_weights`: random
  ResNet weights, with a warning, when the ImageNet files cannot be downloaded (in force while a
  :func:`with_priors` system is built).
- :func:`with_priors` (``system.py``): a subclass of the system whose ``training_step`` adds
  :class:`~plnet_plugin.objective.PLNetPriors` on the target depth.
- :class:`DataModule` (``data.py``): this package's readers in sc_depth_pl's batch format, plus
  the label maps. Needs pytorch-lightning (``pip install "plnet-plugin[lightning]"``).

``docs/sc_depth.md`` is the how-to, with a run against a real checkout.
"""

from __future__ import annotations

from plnet_plugin.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "apply_compat_shims": "plnet_plugin.adapters.sc_depth.shims",
    "remove_compat_shims": "plnet_plugin.adapters.sc_depth.shims",
    "compat_shims": "plnet_plugin.adapters.sc_depth.shims",
    "offline_imagenet_weights": "plnet_plugin.adapters.sc_depth.shims",
    "adapt_epoch_end_hooks": "plnet_plugin.adapters.sc_depth.shims",
    "with_priors": "plnet_plugin.adapters.sc_depth.system",
    "DataModule": "plnet_plugin.adapters.sc_depth.data",
    "SCDepthItems": "plnet_plugin.adapters.sc_depth.data",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
