"""What sc_depth_pl (bf45d4d, written for pytorch-lightning 1.7) needs from current libraries.

:func:`apply_compat_shims` patches library objects in memory, each only when its behaviour is
missing, and never the checkout's files; :func:`remove_compat_shims` undoes what it applied, and
:func:`compat_shims` does both around a block. See its docstring for the list.
:func:`offline_imagenet_weights` is the one behaviour that is not global: it holds while a
:func:`~plnet_plugin.adapters.sc_depth.with_priors` system is built, or inside its ``with`` block.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import urllib.error
import urllib.parse
import warnings
from collections.abc import Callable, Iterator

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
    fails for want of a network (``urllib.error.URLError``) for one of torchvision's ResNet
    ImageNet files does it warn that the network starts from random weights and return the state
    dict of a randomly initialised ResNet of that depth. Any other error (a full disk, a
    permission) is raised as it is.
    """
    builders = _resnet_builders()

    def load_state_dict_from_url(url, model_dir=None, *args, **kwargs):
        try:
            return load(url, model_dir, *args, **kwargs)
        except urllib.error.URLError as error:
            if url not in builders:
                raise
            import torchvision.models

            folder = model_dir or os.path.join(torch.hub.get_dir(), "checkpoints")
            name = kwargs.get("file_name") or os.path.basename(urllib.parse.urlparse(url).path)
            warnings.warn(
                f"RANDOM WEIGHTS: cannot download the ImageNet weights {name} ({error}), so this {builders[url]} "
                f"starts from random weights, not ImageNet's. To use ImageNet weights offline, put the file at "
                f"{os.path.join(folder, name)}",
                stacklevel=2,
            )
            return getattr(torchvision.models, builders[url])(weights=None).state_dict()

    return load_state_dict_from_url


@contextlib.contextmanager
def offline_imagenet_weights() -> Iterator[None]:
    """Inside the block, a ResNet ImageNet file that cannot be downloaded (no network) gives random
    weights with a warning instead of an error (:func:`_offline_safe`); outside it,
    ``torch.hub.load_state_dict_from_url`` and torchvision's copy of it are the libraries' own.

    :func:`~plnet_plugin.adapters.sc_depth.with_priors` systems are built inside it; build the
    checkout's own classes inside it to train them offline.

    Example:
        >>> import torch
        >>> original = torch.hub.load_state_dict_from_url
        >>> with offline_imagenet_weights():
        ...     patched = torch.hub.load_state_dict_from_url is not original
        >>> patched, torch.hub.load_state_dict_from_url is original
        (True, True)
    """
    import torchvision.models._api as api

    saved = torch.hub.load_state_dict_from_url, api.load_state_dict_from_url
    torch.hub.load_state_dict_from_url = _offline_safe(saved[0])
    api.load_state_dict_from_url = _offline_safe(saved[1])
    try:
        yield
    finally:
        torch.hub.load_state_dict_from_url, api.load_state_dict_from_url = saved


def _setter(owner, name: str) -> Callable[[], None]:
    """An undo that puts ``owner.name`` back as it is now (deleted when ``owner`` lacks it)."""
    missing = name not in vars(owner)
    value = vars(owner).get(name)

    def undo() -> None:
        if missing:
            delattr(owner, name)
        else:
            setattr(owner, name, value)

    return undo


def _shim_model_urls() -> Callable[[], None] | None:
    from torchvision.models import resnet

    undo = _setter(resnet, "model_urls")
    return undo if shim_model_urls() else None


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


#: undos of the classes :func:`adapt_epoch_end_hooks` changed, oldest first
_ADAPTED: list[Callable[[], None]] = []


def adapt_epoch_end_hooks(cls: type) -> bool:
    """Give a Lightning 1.x module class the Lightning 2 form of its ``*_epoch_end(outputs)`` hooks.

    For each of ``validation_epoch_end`` / ``test_epoch_end`` defined in ``cls`` itself: the
    matching ``*_step`` appends its return value to a per-instance list, a new
    ``on_*_epoch_end`` passes that list to the old hook (then runs the ``on_*_epoch_end`` the
    class had), and the old name is set to None, which Lightning 2's check for removed hooks
    accepts. A subclass overriding the old hook replaces its parent's, as in Lightning 1.x. One
    dataloader per stage, as in sc_depth_pl. :func:`remove_compat_shims` puts the class back.

    The shims call it for every class defined after :func:`apply_compat_shims`; call it on a class
    defined before.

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
        _ADAPTED.extend(_setter(cls, name) for name in (step_name, hook_name, old))
        if getattr(step, "_plnet_collects", None) != buffer:
            setattr(cls, step_name, _collecting(step, buffer))
        hook = getattr(cls, hook_name)
        setattr(cls, hook_name, _feeding(epoch_end, getattr(hook, "_plnet_feeds", hook), buffer))
        setattr(cls, old, None)
        changed = True
    return changed


def _restore_adapted() -> None:
    while _ADAPTED:
        _ADAPTED.pop()()


def _shim_epoch_end_hooks() -> Callable[[], None] | None:
    try:
        from pytorch_lightning import LightningModule
    except ImportError:
        return None
    if hasattr(LightningModule, "validation_epoch_end"):
        return None  # Lightning 1.x
    current = LightningModule.__dict__.get("__init_subclass__")
    undo = _setter(LightningModule, "__init_subclass__")

    def __init_subclass__(cls, **kwargs):
        if current is not None:
            current.__func__(cls, **kwargs)
        else:
            super(LightningModule, cls).__init_subclass__(**kwargs)
        adapt_epoch_end_hooks(cls)

    LightningModule.__init_subclass__ = classmethod(__init_subclass__)

    def remove() -> None:
        undo()
        _restore_adapted()

    return remove


def _add_images(self, tag, img_tensor, global_step=None, *args, **kwargs) -> None:
    """Write (N, 3, H, W) images in [0, 1] as one PNG grid under ``<log_dir>/images``."""
    from torchvision.utils import save_image

    folder = os.path.join(self.log_dir, "images")
    os.makedirs(folder, exist_ok=True)
    name = f"{tag.replace('/', '_')}_{0 if global_step is None else int(global_step):06d}.png"
    images = torch.as_tensor(img_tensor).detach().float().cpu()
    save_image(images if images.ndim == 4 else images[None], os.path.join(folder, name))


def _shim_csv_images() -> Callable[[], None] | None:
    try:
        from lightning_fabric.loggers.csv_logs import _ExperimentWriter
    except ImportError:
        return None
    if hasattr(_ExperimentWriter, "add_images"):
        return None
    undos = [_setter(_ExperimentWriter, "add_images"), _setter(_ExperimentWriter, "add_image")]
    _ExperimentWriter.add_images = _add_images
    _ExperimentWriter.add_image = _add_images
    return lambda: [undo() for undo in undos]


def _ignore(*args, **kwargs) -> None:
    return None


class NullLogger:
    """What a :func:`~plnet_plugin.adapters.sc_depth.with_priors` system's ``logger`` is without a
    logger: every call on it or on its ``experiment`` does nothing, and it is falsy
    (``if self.logger:`` still reads "no logger")."""

    def __bool__(self) -> bool:
        return False

    def __getattr__(self, name: str):
        return self if name == "experiment" else _ignore


NULL_LOGGER = NullLogger()


def _loading_with(load, allowed: list):
    """``load`` run with ``allowed`` classes accepted by ``torch.load(weights_only=True)``, through
    ``torch.serialization.safe_globals``; torch versions without it (before 2.5) load as they are,
    their ``torch.load`` defaulting to ``weights_only=False``."""
    safe_globals = getattr(torch.serialization, "safe_globals", None)

    def pl_load(*args, **kwargs):
        with safe_globals(allowed) if safe_globals is not None else contextlib.nullcontext():
            return load(*args, **kwargs)

    return pl_load


def _shim_namespace_checkpoints() -> Callable[[], None] | None:
    try:
        import lightning_fabric.plugins.io.torch_io as torch_io
        import pytorch_lightning.core.saving as saving
    except ImportError:
        return None
    undos = [_setter(saving, "pl_load"), _setter(torch_io, "pl_load")]
    saving.pl_load = _loading_with(saving.pl_load, [argparse.Namespace])          # LightningModule.load_from_checkpoint
    torch_io.pl_load = _loading_with(torch_io.pl_load, [argparse.Namespace])      # Trainer.fit(ckpt_path=...)
    return lambda: [undo() for undo in undos]


#: shim name -> function applying it, returning its undo (None: not needed); see :func:`apply_compat_shims`
SHIMS: dict[str, Callable[[], Callable[[], None] | None]] = {
    "torchvision.models.resnet.model_urls": _shim_model_urls,
    "Lightning 2 epoch-end hooks": _shim_epoch_end_hooks,
    "CSVLogger add_images": _shim_csv_images,
    "argparse.Namespace in Lightning checkpoints": _shim_namespace_checkpoints,
}

#: shim name -> undo of the shims applied and not yet removed
_APPLIED: dict[str, Callable[[], None]] = {}


def apply_compat_shims() -> tuple[str, ...]:
    """Let an unmodified sc_depth_pl checkout run on current torch, torchvision and Lightning 2.

    Call it before importing the checkout's modules. Each shim patches only what is missing and
    not yet applied, so a second call (or old libraries) changes nothing;
    :func:`remove_compat_shims` undoes them:

    - ``torchvision.models.resnet.model_urls`` (removed in torchvision 0.13), read by the pose
      network's two-image encoder when pretrained: the URLs of torchvision's ``IMAGENET1K_V1`` files.
    - Lightning 2 epoch-end hooks: ``LightningModule`` subclasses defined after the call that
      define ``validation_epoch_end(outputs)`` or ``test_epoch_end(outputs)`` (removed in
      Lightning 2.0, which refuses to train such a module) get them called from
      ``on_validation_epoch_end`` / ``on_test_epoch_end`` with the collected step outputs
      (:func:`adapt_epoch_end_hooks`, which also adapts a class defined before). Classes defined
      before the call are left as they are.
    - ``CSVLogger`` images: the checkout calls ``self.logger.experiment.add_images`` (v1 and v3 in
      validation, v2 every 100 training steps), which only TensorBoard's logger has. Lightning's
      ``CSVLogger`` (the default when TensorBoard is not installed) gains ``add_images`` /
      ``add_image``, writing PNG grids to ``<log_dir>/images/``. (With ``logger=False`` a
      :func:`~plnet_plugin.adapters.sc_depth.with_priors` system's ``logger`` is a falsy
      :class:`NullLogger` on which such calls do nothing; ``LightningModule.logger`` itself is
      untouched.)
    - ``argparse.Namespace`` in Lightning checkpoints: the checkout saves its options namespace as
      the hyperparameters, which ``torch.load(weights_only=True)`` (the default since torch 2.6)
      refuses, so ``load_from_checkpoint`` (its ``test.py``, ``inference.py``) and resuming would
      fail. Lightning's checkpoint loads (``LightningModule.load_from_checkpoint``,
      ``Trainer.fit(ckpt_path=...)``) run with ``argparse.Namespace`` allowed, through
      ``torch.serialization.safe_globals``; other ``torch.load`` calls are untouched.

    ImageNet weights offline are not a global shim: see :func:`offline_imagenet_weights`.

    Returns:
        The names of the shims applied by this call (empty when nothing was missing).

    Example:
        >>> applied = apply_compat_shims()
        >>> import torchvision.models.resnet as resnet
        >>> "resnet18" in resnet.model_urls, apply_compat_shims()
        (True, ())
    """
    applied = []
    for name, shim in SHIMS.items():
        if name in _APPLIED:
            continue
        undo = shim()
        if undo is not None:
            _APPLIED[name] = undo
            applied.append(name)
    return tuple(applied)


def remove_compat_shims() -> tuple[str, ...]:
    """Undo every shim :func:`apply_compat_shims` applied, newest first: the library objects and
    the classes :func:`adapt_epoch_end_hooks` changed are as they were before. Returns the names."""
    removed = list(reversed(_APPLIED))
    for name in removed:
        _APPLIED.pop(name)()
    return tuple(removed)


@contextlib.contextmanager
def compat_shims() -> Iterator[tuple[str, ...]]:
    """:func:`apply_compat_shims` for the ``with`` block only: the shims it applied are removed on
    exit (those applied before the block stay). Yields the names applied."""
    applied = apply_compat_shims()
    try:
        yield applied
    finally:
        for name in reversed(applied):
            _APPLIED.pop(name)()
