"""Library behaviours that Monodepth2 (nianticlabs/monodepth2 at b676244) needs and current libraries lack.

:func:`apply_compat_shims` restores them, each only when missing, without editing the checkout.
"""

from __future__ import annotations

from plnet_plugin.adapters.compat import shim_model_urls


class _JitterParams(tuple):
    """torchvision's ``ColorJitter.get_params`` result that can also be called as a transform.

    Current torchvision returns ``(fn_idx, brightness, contrast, saturation, hue)``; torchvision
    before 0.8 returned a transform, which Monodepth2 calls on each PIL image. Being a tuple keeps
    ``ColorJitter.forward`` (which unpacks it) working; ``__call__`` applies the same adjustments
    in the same order to a PIL image or a tensor.
    """

    def __call__(self, img):
        from torchvision.transforms import functional as TF

        order, *factors = self
        adjust = (TF.adjust_brightness, TF.adjust_contrast, TF.adjust_saturation, TF.adjust_hue)
        for i in order.tolist():
            if factors[i] is not None:
                img = adjust[i](img, factors[i])
        return img


def _shim_antialias() -> bool:
    from PIL import Image

    if hasattr(Image, "ANTIALIAS"):
        return False
    Image.ANTIALIAS = Image.LANCZOS
    return True


def _shim_color_jitter() -> bool:
    from torchvision.transforms import ColorJitter

    current = ColorJitter.get_params
    if getattr(current, "_plnet_shim", False) or callable(current((1.0, 1.0), None, None, None)):
        return False

    def get_params(brightness=None, contrast=None, saturation=None, hue=None):
        ranges = ColorJitter(brightness or 0, contrast or 0, saturation or 0, hue or 0)
        return _JitterParams(current(ranges.brightness, ranges.contrast, ranges.saturation, ranges.hue))

    get_params._plnet_shim = True
    get_params.__doc__ = _JitterParams.__doc__
    ColorJitter.get_params = staticmethod(get_params)
    return True


def _shim_iterator_next() -> bool:
    from torch.utils.data.dataloader import _BaseDataLoaderIter

    if hasattr(_BaseDataLoaderIter, "next"):
        return False
    _BaseDataLoaderIter.next = lambda self: self.__next__()
    return True


#: shim name -> function applying it when missing; see :func:`apply_compat_shims`
SHIMS = {
    "PIL.Image.ANTIALIAS": _shim_antialias,
    "ColorJitter.get_params": _shim_color_jitter,
    "torchvision.models.resnet.model_urls": shim_model_urls,
    "DataLoader iterator .next()": _shim_iterator_next,
}


def apply_compat_shims() -> tuple[str, ...]:
    """Restore the four library behaviours Monodepth2 (b676244) needs and current libraries lack.

    Each shim patches only what is missing, so calling this twice (or on old libraries) is
    harmless. Call it before importing the checkout's ``trainer`` module.

    - ``PIL.Image.ANTIALIAS`` (removed in Pillow 10): set to ``Image.LANCZOS``, the same filter.
    - ``torchvision.transforms.ColorJitter.get_params(b, c, s, h)``: returns the current tuple
      ``(fn_idx, b, c, s, h)`` as a tuple that can also be called on an image (what Monodepth2's
      dataset does), so torchvision's own ``ColorJitter`` keeps working. Scalars are accepted as
      in ``ColorJitter(...)``.
    - ``torchvision.models.resnet.model_urls`` (removed in torchvision 0.13), read by Monodepth2's
      multi-image ``ResnetEncoder`` when pretrained: the URLs of torchvision's ``IMAGENET1K_V1``
      weights, the files torchvision itself caches. Nothing is downloaded here; offline, train with
      ``--weights_init scratch`` or put the file in ``$TORCH_HOME/hub/checkpoints``.
    - ``iterator.next()`` (Python 2 style, called by ``Trainer.val``): DataLoader iterators gain a
      ``next`` method equal to ``__next__``.

    Returns:
        The names of the shims applied by this call (empty when nothing was missing).

    Example:
        >>> from PIL import Image
        >>> applied = apply_compat_shims()
        >>> Image.ANTIALIAS == Image.LANCZOS, apply_compat_shims()
        (True, ())
    """
    return tuple(name for name, shim in SHIMS.items() if shim())
