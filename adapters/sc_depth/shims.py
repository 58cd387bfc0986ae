"""What sc_depth_pl (bf45d4d, written for pytorch-lightning 1.7) needs from current libraries.

:func:`apply_compat_shims` patches library objects in memory, each only when its behaviour is
missing, and never the checkout's files. See its docstring for the list.
"""

from __future__ import annotations

import argparse
import os
import urllib.parse
import warnings

import torch

from plnet_plugin.adapters.compat import resnet_weights, shim_model_urls

#: Lightning 1.x epoch-end hooks -> (the step whose outputs they received, the Lightning 2 hook)
EPOCH_END_HOOKS = {
    "validation_epoch_end": ("validation_step", "on_validation_epoch_end"),
    "test_epoch_end": ("test_step", "on_test_epoch_end"),
}


# --------------------------------------------------------------------------- ImageNet weights


def _resnet_builders() -> dict[str, str]:
    """URL of each torchvision ResNet ImageNet file -> the builder's name in torchvision.models."""
    return {weights.url: name for name, enum in resnet_weights().items() for weights in enum}


def _offline_safe(load):
    """``load_state_dict_from_url`` that returns random ResNet weights when the download fails.

    A cached file loads as before; an uncached one is downloaded as before. Only when that download
    raises ``OSError`` (no network: ``URLError`` is one) for one of torchvision's ResNet ImageNet
    files does it warn and return the state dict of a randomly initialised ResNet of that depth,
    so the network trains from scratch instead of the run failing.
    """
    builders = _resnet_builders()

    def load_state_dict_from_url(url, model_dir=None, *args, **kwargs):
        try:
            return load(url, model_dir, *args, **kwargs)
        except OSError as error:
            if url not in builders:
                raise
            import torchvision.models

            folder = model_dir or os.path.join(torch.hub.get_dir(), "checkpoints")
            name = kwargs.get("file_name") or os.path.basename(urllib.parse.urlparse(url).path)
            warnings.warn(
                f"cannot download the ImageNet weights {name} ({error}); the {builders[url]} starts from random "
                f"weights. To use ImageNet weights offline, put the file at {os.path.join(folder, name)}",
                stacklevel=2,
            )
            return getattr(torchvision.models, builders[url])(weights=None).state_dict()

    load_state_dict_from_url._plnet_shim = True
    return load_state_dict_from_url


def _shim_offline_weights() -> bool:
    import torchvision.models._api as api

    if getattr(torch.hub.load_state_dict_from_url, "_plnet_shim", False):
        return False
    torch.hub.load_state_dict_from_url = _offline_safe(torch.hub.load_state_dict_from_url)
    api.load_state_dict_from_url = _offline_safe(api.load_state_dict_from_url)
    return True


# --------------------------------------------------------------------------- Lightning 2


def _collecting(step, buffer: str):
    def collecting_step(self, *args, **kwargs):
        out = step(self, *args, **kwargs)
        self.__dict__.setdefault(buffer, []).append(out)
        return out

    collecting_step._plnet_collects = buffer
    return collecting_step


def _feeding(epoch_end, hook, buffer: str):
    def on_epoch_end(self):
        epoch_end(self, self.__dict__.pop(buffer, []))
        hook(self)

    on_epoch_end._plnet_feeds = hook
    return on_epoch_end


def adapt_epoch_end_hooks(cls: type) -> bool:
    """Give a Lightning 1.x module class the Lightning 2 form of its ``*_epoch_end(outputs)`` hooks.

    For each of ``validation_epoch_end`` / ``test_epoch_end`` defined in ``cls`` itself: the
    matching ``*_step`` appends its return value to a per-instance list, a new
    ``on_*_epoch_end`` passes that list to the old hook (then runs the ``on_*_epoch_end`` the
    class had), and the old name is set to None, which Lightning 2's check for removed hooks
    accepts. A subclass overriding the old hook replaces its parent's, as in Lightning 1.x. One
    dataloader per stage, as in sc_depth_pl.

    Returns:
        Whether ``cls`` was changed.
    """
    changed = False
    for old, (step_name, hook_name) in EPOCH_END_HOOKS.items():
        epoch_end = cls.__dict__.get(old)
        if not callable(epoch_end):
            continue
        buffer = f"_plnet_{step_name}_outputs"
        step = getattr(cls, step_name)
        if getattr(step, "_plnet_collects", None) != buffer:
            setattr(cls, step_name, _collecting(step, buffer))
        hook = getattr(cls, hook_name)
        setattr(cls, hook_name, _feeding(epoch_end, getattr(hook, "_plnet_feeds", hook), buffer))
        setattr(cls, old, None)
        changed = True
    return changed


def _subclasses(cls: type) -> list[type]:
    found = []
    for sub in cls.__subclasses__():
        found += [sub, *_subclasses(sub)]
    return found


def _shim_epoch_end_hooks() -> bool:
    try:
        from pytorch_lightning import LightningModule
    except ImportError:
        return False
    current = LightningModule.__dict__.get("__init_subclass__")
    if hasattr(LightningModule, "validation_epoch_end") or getattr(getattr(current, "__func__", None), "_plnet_shim", False):
        return False  # Lightning 1.x, or already applied

    def __init_subclass__(cls, **kwargs):
        if current is not None:
            current.__func__(cls, **kwargs)
        else:
            super(LightningModule, cls).__init_subclass__(**kwargs)
        adapt_epoch_end_hooks(cls)

    __init_subclass__._plnet_shim = True
    LightningModule.__init_subclass__ = classmethod(__init_subclass__)
    for sub in _subclasses(LightningModule):
        adapt_epoch_end_hooks(sub)
    return True


def _add_images(self, tag, img_tensor, global_step=None, *args, **kwargs) -> None:
    """Write (N, 3, H, W) images in [0, 1] as one PNG grid under ``<log_dir>/images``."""
    from torchvision.utils import save_image

    folder = os.path.join(self.log_dir, "images")
    os.makedirs(folder, exist_ok=True)
    name = f"{tag.replace('/', '_')}_{0 if global_step is None else int(global_step):06d}.png"
    images = torch.as_tensor(img_tensor).detach().float().cpu()
    save_image(images if images.ndim == 4 else images[None], os.path.join(folder, name))


def _shim_csv_images() -> bool:
    try:
        from lightning_fabric.loggers.csv_logs import _ExperimentWriter
    except ImportError:
        return False
    if hasattr(_ExperimentWriter, "add_images"):
        return False
    _ExperimentWriter.add_images = _add_images
    _ExperimentWriter.add_image = _add_images
    return True


def _ignore(*args, **kwargs) -> None:
    return None


class NullLogger:
    """What ``LightningModule.logger`` returns without a logger: every call on it or on its
    ``experiment`` does nothing, and it is falsy (``if self.logger:`` still reads "no logger")."""

    def __bool__(self) -> bool:
        return False

    def __getattr__(self, name: str):
        return self if name == "experiment" else _ignore


NULL_LOGGER = NullLogger()


def _shim_missing_logger() -> bool:
    try:
        from pytorch_lightning import LightningModule
    except ImportError:
        return False
    current = LightningModule.logger
    if getattr(current.fget, "_plnet_shim", False):
        return False

    def logger(self):
        found = current.fget(self)
        return NULL_LOGGER if found is None else found

    logger._plnet_shim = True
    LightningModule.logger = property(logger, doc=current.__doc__)
    return True


def _allowing_namespace(load):
    def pl_load(*args, **kwargs):
        with torch.serialization.safe_globals([argparse.Namespace]):
            return load(*args, **kwargs)

    pl_load._plnet_shim = True
    return pl_load


def _shim_namespace_checkpoints() -> bool:
    try:
        import lightning_fabric.plugins.io.torch_io as torch_io
        import pytorch_lightning.core.saving as saving
    except ImportError:
        return False
    if getattr(saving.pl_load, "_plnet_shim", False):
        return False
    saving.pl_load = _allowing_namespace(saving.pl_load)          # LightningModule.load_from_checkpoint
    torch_io.pl_load = _allowing_namespace(torch_io.pl_load)      # Trainer.fit(ckpt_path=...)
    return True


#: shim name -> function applying it when missing; see :func:`apply_compat_shims`
SHIMS = {
    "torchvision.models.resnet.model_urls": shim_model_urls,
    "ImageNet weights offline": _shim_offline_weights,
    "Lightning 2 epoch-end hooks": _shim_epoch_end_hooks,
    "CSVLogger add_images": _shim_csv_images,
    "LightningModule.logger without a logger": _shim_missing_logger,
    "argparse.Namespace in Lightning checkpoints": _shim_namespace_checkpoints,
}


def apply_compat_shims() -> tuple[str, ...]:
    """Let an unmodified sc_depth_pl checkout run on current torch, torchvision and Lightning 2.

    Call it before importing the checkout's modules. Each shim patches only what is missing, so a
    second call (or old libraries) changes nothing:

    - ``torchvision.models.resnet.model_urls`` (removed in torchvision 0.13), read by the pose
      network's two-image encoder when pretrained: the URLs of torchvision's ``IMAGENET1K_V1`` files.
    - ImageNet weights offline: the checkout's ``DepthNet`` and ``PoseNet`` default to
      ``pretrained=True``. ``torch.hub.load_state_dict_from_url`` (and torchvision's copy of it)
      still loads a cached file and still downloads an uncached one; when the download fails with
      ``OSError`` (offline) for a torchvision ResNet file, it warns and returns a randomly
      initialised ResNet's weights, so the network starts from scratch instead of the run failing.
    - Lightning 2 epoch-end hooks: ``LightningModule`` subclasses that define
      ``validation_epoch_end(outputs)`` or ``test_epoch_end(outputs)`` (removed in Lightning 2.0,
      which refuses to train such a module) get them called from ``on_validation_epoch_end`` /
      ``on_test_epoch_end`` with the collected step outputs (:func:`adapt_epoch_end_hooks`); classes
      defined before the call are adapted too.
    - logger fallback: the checkout calls ``self.logger.experiment.add_images`` (v1 and v3 in
      validation, v2 every 100 training steps), which only TensorBoard's logger has. Lightning's
      ``CSVLogger`` (the default when TensorBoard is not installed) gains ``add_images`` /
      ``add_image``, writing PNG grids to ``<log_dir>/images/``; with ``logger=False``,
      ``LightningModule.logger`` returns a falsy :class:`NullLogger` on which such calls do nothing.
    - ``argparse.Namespace`` in Lightning checkpoints: the checkout saves its options namespace as
      the hyperparameters, which ``torch.load(weights_only=True)`` (the default since torch 2.6)
      refuses, so ``load_from_checkpoint`` (its ``test.py``, ``inference.py``) and resuming failed.
      Lightning's checkpoint loads (``LightningModule.load_from_checkpoint``,
      ``Trainer.fit(ckpt_path=...)``) now run with ``argparse.Namespace`` allowed, through
      ``torch.serialization.safe_globals``; other ``torch.load`` calls are untouched.

    Returns:
        The names of the shims applied by this call (empty when nothing was missing).

    Example:
        >>> applied = apply_compat_shims()
        >>> import torchvision.models.resnet as resnet
        >>> "resnet18" in resnet.model_urls, apply_compat_shims()
        (True, ())
    """
    return tuple(name for name, shim in SHIMS.items() if shim())
