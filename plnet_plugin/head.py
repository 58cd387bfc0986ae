"""PLNet's planar-coefficient depth head and a helper that puts it on any decoder."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager

import torch
from torch import nn

from plnet_plugin.geometry import coefficients_to_disparity, coefficients_to_normals, pixel_rays
from plnet_plugin.validation import check_intrinsics, check_same_grid, check_tensor

#: the reference code's guard in depth = 1 / (disp + eps)
DISPARITY_EPS = 1e-7
#: what the three output channels of :class:`PlanarHead` stand for
PARAMETERISATIONS = ("coefficients", "disparity")


class PlanarHead(nn.Module):
    """Predict local plane coefficients and convert them to depth (Sec. 3.2, Eq. 6 and 8).

    One 3x3 reflection-padded convolution maps decoder features to three channels c~ with no
    activation (as in the paper); :func:`~plnet_plugin.geometry.coefficients_to_disparity` turns
    them into coefficients c and inverse depth c . p.

    Depth bounds: with ``min_depth`` and ``max_depth`` both None (default, the paper's code) the
    depth is ``1 / (disp + 1e-7)``, unbounded. With both given, the inverse depth is mapped smoothly
    and monotonically into [1/max_depth, 1/min_depth]:
    ``d' = a + (b - a) tanh(disp / (b - a))`` with a = 1/max_depth, b = 1/min_depth, and depth
    = 1/d'. Near a, d' ~ a + disp, so the map only shifts inverse depth by 1/max_depth until it
    saturates; planes are then planar only up to that shift.

    Parameterisation: ``"coefficients"`` (default, the paper) reads the three channels as c~.
    ``"disparity"`` reads them as the plane at the pixel given by its inverse depth and its two
    slopes: channel 0 through Monodepth2's sigmoid map gives d in [1/max_depth, 1/min_depth]
    (bounds required, 0.1-10 m in the trainer), channels 1 and 2 are s_x, s_y, and
    c = (s_x, s_y, d - s_x x - s_y y) for the pixel's ray p = (x, y, 1), so that c . p = d exactly.
    The coefficients mean what they mean in the paper (c . X = 1 on the local plane; L_cos, the
    normals and the consistency terms take them unchanged), while the depth is conditioned like the
    sigmoid disparity head's, whatever direction the raw output points in. Modulation does not
    apply (d > 0 by construction). A trained disparity head converts to this head exactly
    (:meth:`from_disparity_conv`: its convolution becomes channel 0, the slopes start at 0), which
    is how a disparity network is fine-tuned with the planar head.

    Initialisation: with ``init_depth`` None (default, the paper's code) the convolution keeps
    PyTorch's random initialisation, so the head starts as a random field of planes (in the bundled
    network at 96x128 its depth spans about 3-250 m, median 8 m). With ``init_depth`` = d the
    weights start at zero and the bias at c~ = (0, 0, b), the same coefficients at every pixel,
    the way a sigmoid disparity head starts near a constant depth: with modulation b = 1/(2d) and
    1/Z = b (1 + |p|), so Z = d on the optical axis and 2d / (1 + |p|) elsewhere (0.89 d in the
    corners at 128x96 with fx = 104 px); without, b = 1/d and Z = d everywhere. The weights get
    gradients from the first step, since the features are not zero.

    Args:
        in_channels: channels C of the decoder features.
        modulation: apply the angle-halving modulation (Eq. 8); False gives ReLU(c~ . p).
        min_depth: lower depth bound in metres, or None.
        max_depth: upper depth bound in metres, or None.
        init_depth: starting depth in metres of a plane initialisation, or None (random init);
            ``"coefficients"`` only.
        parameterisation: ``"coefficients"`` (c~, Eq. 6 and 8) or ``"disparity"`` (sigmoid inverse
            depth and two slopes; needs ``min_depth`` and ``max_depth``).

    Shape:
        - features: (B, C, H, W) float.
        - rays: (B, 3, H, W) or (1, 3, H, W) from :func:`~plnet_plugin.geometry.pixel_rays` at the same (H, W).
        - output: dict with ``"raw"`` (c~), ``"coeff"`` (modulated c), ``"normal"`` (unit, -c/|c|),
          each (B, 3, H, W), and ``"disp"`` (inverse depth used for ``depth``) and ``"depth"``,
          each (B, 1, H, W). The geometry after the convolution is computed in float32 at least,
          so float16 and bfloat16 features (mixed precision) give float32 outputs and no 1/0
          where the clipped disparity is 0.

    Example:
        >>> import plnet_plugin as pp
        >>> head = PlanarHead(in_channels=16)
        >>> rays = pp.pixel_rays(torch.tensor([[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]]), 12, 16)
        >>> out = head(torch.randn(1, 16, 12, 16), rays)
        >>> sorted(out), out["depth"].shape
        (['coeff', 'depth', 'disp', 'normal', 'raw'], torch.Size([1, 1, 12, 16]))
    """

    def __init__(
        self,
        in_channels: int,
        modulation: bool = True,
        min_depth: float | None = None,
        max_depth: float | None = None,
        init_depth: float | None = None,
        parameterisation: str = "coefficients",
    ) -> None:
        super().__init__()
        if parameterisation not in PARAMETERISATIONS:
            raise ValueError(f"parameterisation must be one of {PARAMETERISATIONS}, got {parameterisation!r}")
        if parameterisation == "disparity" and (min_depth is None or init_depth is not None):
            raise ValueError("parameterisation='disparity' needs min_depth and max_depth and takes no init_depth")
        if int(in_channels) < 1:
            raise ValueError(f"in_channels must be positive, got {in_channels}")
        if (min_depth is None) != (max_depth is None):
            raise ValueError(f"give both min_depth and max_depth or neither, got {min_depth}, {max_depth}")
        if min_depth is not None and not 0 < min_depth < max_depth:
            raise ValueError(f"need 0 < min_depth < max_depth, got {min_depth}, {max_depth}")
        self.modulation = modulation
        self.parameterisation = parameterisation
        self.min_depth = min_depth
        self.max_depth = max_depth
        if init_depth is not None and not init_depth > 0:
            raise ValueError(f"init_depth must be > 0 metres or None, got {init_depth}")
        self.conv = nn.Sequential(nn.ReflectionPad2d(1), nn.Conv2d(int(in_channels), 3, kernel_size=3))
        if init_depth is not None:
            with torch.no_grad():
                self.conv[1].weight.zero_()
                self.conv[1].bias.copy_(torch.tensor([0.0, 0.0, (0.5 if modulation else 1.0) / float(init_depth)]))

    def bound_disparity(self, disp: torch.Tensor) -> torch.Tensor:
        """Map inverse depth into [1/max_depth, 1/min_depth] when bounds are set (see class doc)."""
        if self.min_depth is None:
            return disp
        low, high = 1.0 / self.max_depth, 1.0 / self.min_depth
        return low + (high - low) * torch.tanh(disp / (high - low))

    @classmethod
    def from_disparity_conv(cls, conv: nn.Conv2d, min_depth: float, max_depth: float) -> "PlanarHead":
        """The ``"disparity"`` head that predicts what a trained sigmoid disparity head predicts.

        ``conv`` is the head's 3x3 convolution (reflection-padded, one output channel, sigmoid
        mapped to [1/max_depth, 1/min_depth], as Monodepth2's ``dispconv``). Its weights become
        channel 0; the slope channels start at zero, so the first prediction is the disparity
        head's depth exactly, with fronto-parallel planes, and training takes it from there.

        Example:
            >>> conv = nn.Conv2d(8, 1, 3)
            >>> head = PlanarHead.from_disparity_conv(conv, 0.1, 10.0)
            >>> feats = torch.randn(1, 8, 6, 8)
            >>> rays = torch.ones(1, 3, 6, 8)
            >>> want = 1 / (0.1 + 9.9 * torch.sigmoid(conv(nn.ReflectionPad2d(1)(feats))))
            >>> bool(torch.allclose(head(feats, rays)["depth"], want, rtol=1e-5))
            True
        """
        if conv.out_channels != 1 or conv.kernel_size != (3, 3):
            raise ValueError(f"conv must be a 3x3 convolution with one output channel, got {conv}")
        head = cls(conv.in_channels, min_depth=min_depth, max_depth=max_depth, parameterisation="disparity")
        head.load_disparity_conv(conv.weight, conv.bias)
        return head

    def load_disparity_conv(self, weight: torch.Tensor, bias: torch.Tensor) -> None:
        """Set channel 0 of a ``"disparity"`` head to a disparity head's (1, C, 3, 3) weight and (1,)
        bias, and the slope channels to zero (see :meth:`from_disparity_conv`)."""
        if self.parameterisation != "disparity":
            raise ValueError("load_disparity_conv needs parameterisation='disparity'")
        conv = self.conv[1]
        if tuple(weight.shape) != (1, *conv.weight.shape[1:]) or tuple(bias.shape) != (1,):
            raise ValueError(f"weight (1, {conv.in_channels}, 3, 3) and bias (1,) expected, "
                             f"got {tuple(weight.shape)} and {tuple(bias.shape)}")
        with torch.no_grad():
            conv.weight.zero_()
            conv.bias.zero_()
            conv.weight[:1].copy_(weight)
            conv.bias[:1].copy_(bias)

    def forward(self, features: torch.Tensor, rays: torch.Tensor) -> dict[str, torch.Tensor]:
        check_tensor(features, "features", 4)
        check_tensor(rays, "rays", 4, channels=3)
        check_same_grid(features, "features", rays, "rays", broadcast_batch=True)
        raw = self.conv(features)
        geometry = torch.promote_types(raw.dtype, torch.float32)  # float16 / bfloat16 (mixed precision): float32
        raw, rays = raw.to(geometry), rays.to(geometry)
        if self.parameterisation == "disparity":
            low, high = 1.0 / self.max_depth, 1.0 / self.min_depth
            disp = low + (high - low) * torch.sigmoid(raw[:, :1])
            slopes = raw[:, 1:]
            offset = disp - (slopes * rays[:, :2]).sum(1, keepdim=True)
            coeff = torch.cat([slopes, offset], dim=1)
        else:
            coeff, disp = coefficients_to_disparity(raw, rays, modulation=self.modulation)
            disp = self.bound_disparity(disp)
        return {
            "raw": raw,
            "coeff": coeff,
            "normal": coefficients_to_normals(coeff),
            "disp": disp,
            "depth": 1.0 / (disp + DISPARITY_EPS),
        }


def rays_at(rays: Mapping[int, torch.Tensor] | torch.Tensor, scale: int, height: int, width: int) -> torch.Tensor:
    """Rays for a feature map of (height, width) at ``scale``.

    ``rays`` is either a dict {scale: (B, 3, H_s, W_s)} or the full-resolution rays (B, 3, H, W). In
    the second case the feature map must divide the image evenly, (H, W) = f (height, width); the
    rays of the intrinsics scaled by 1/f at integer pixels are then exactly ``rays[..., ::f, ::f]``.
    """
    if isinstance(rays, Mapping):
        if scale not in rays:
            raise ValueError(f"rays has no entry for scale {scale}; got scales {sorted(rays)}")
        found = rays[scale]
    else:
        check_tensor(rays, "rays", 4, channels=3)
        full_h, full_w = rays.shape[-2:]
        factor = full_h // height
        if factor < 1 or full_h != factor * height or full_w != factor * width:
            raise ValueError(
                f"feature map {height}x{width} at scale {scale} does not divide rays {full_h}x{full_w}; "
                "pass rays as a dict {scale: rays} built with pixel_rays at each resolution"
            )
        found = rays[..., ::factor, ::factor]
    if found.shape[-2:] != (height, width):
        raise ValueError(f"rays for scale {scale} have shape {tuple(found.shape)}, features are {height}x{width}")
    return found


class PlanarDepthNet(nn.Module):
    """An existing depth network with :class:`PlanarHead` on some of its decoder layers.

    Built by :func:`wrap_depth_net`; see there.
    """

    def __init__(self, net: nn.Module, heads: Mapping[int, PlanarHead], feature_modules: Mapping[int, str]) -> None:
        super().__init__()
        self.net = net
        self.heads = nn.ModuleDict({str(s): h for s, h in heads.items()})
        self.feature_modules = dict(feature_modules)
        self._features: dict[int, torch.Tensor] = {}
        modules = dict(net.named_modules())
        for scale, name in self.feature_modules.items():
            if name not in modules:
                raise ValueError(f"feature_modules[{scale}] = {name!r} is not a module of the network")
            modules[name].register_forward_hook(self._capture(scale))

    def _capture(self, scale: int):
        def hook(module, inputs, output):
            self._features[scale] = output

        return hook

    def forward(self, image: torch.Tensor, rays: Mapping[int, torch.Tensor] | torch.Tensor) -> dict:
        self._features = {}
        self.net(image)
        features, self._features = self._features, {}
        missing = set(self.feature_modules) - set(features)
        if missing:
            raise RuntimeError(f"the network's forward did not run the feature modules of scales {sorted(missing)}")
        outputs = {}
        for scale, feat in features.items():
            if not isinstance(feat, torch.Tensor) or feat.ndim != 4:
                raise RuntimeError(f"module {self.feature_modules[scale]!r} must output a (B, C, H, W) tensor")
            outputs[scale] = self.heads[str(scale)](feat, rays_at(rays, scale, *feat.shape[-2:]))
        return outputs


def wrap_depth_net(
    net: nn.Module,
    feature_modules: Mapping[int, str],
    in_channels: int | Mapping[int, int],
    modulation: bool = True,
    min_depth: float | None = None,
    max_depth: float | None = None,
    init_depth: float | None = None,
    parameterisation: str = "coefficients",
) -> PlanarDepthNet:
    """Attach :class:`PlanarHead` to named feature layers of an existing depth network.

    Forward hooks capture the outputs of the modules named in ``feature_modules`` (dotted names
    from ``net.named_modules()``); each feeds a new PlanarHead. The original network's own output is
    not used; gradients of the heads flow into ``net``.

    Args:
        net: any module whose ``forward(image)`` runs the named layers.
        feature_modules: {scale: dotted module name}, e.g. ``{0: "decoder.upconv_0_1"}``.
        in_channels: channels of those layers' outputs, one int for all or {scale: C}.
        modulation, min_depth, max_depth, init_depth, parameterisation: passed to each
            :class:`PlanarHead`.

    Returns:
        A :class:`PlanarDepthNet` whose ``forward(image, rays)`` returns
        {scale: PlanarHead output dict}; ``rays`` is a dict {scale: (B, 3, H_s, W_s)} or the
        full-resolution rays (B, 3, H, W) when each feature map divides the image evenly.

    Example:
        >>> import plnet_plugin as pp
        >>> net = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.ELU(), nn.Conv2d(8, 1, 1))
        >>> wrapped = wrap_depth_net(net, {0: "1"}, in_channels=8)
        >>> rays = pp.pixel_rays(torch.tensor([[10.0, 0, 4], [0, 10.0, 3], [0, 0, 1]]), 6, 8)
        >>> wrapped(torch.rand(2, 3, 6, 8), rays)[0]["depth"].shape
        torch.Size([2, 1, 6, 8])
    """
    if not feature_modules:
        raise ValueError("feature_modules must name at least one layer, e.g. {0: 'decoder.conv0'}")
    if isinstance(in_channels, Mapping):
        missing = set(feature_modules) - set(in_channels)
        if missing:
            raise ValueError(f"in_channels has no entry for scales {sorted(missing)}")
        channels = dict(in_channels)
    else:
        channels = {scale: int(in_channels) for scale in feature_modules}
    heads = {
        scale: PlanarHead(channels[scale], modulation=modulation, min_depth=min_depth, max_depth=max_depth,
                          init_depth=init_depth, parameterisation=parameterisation)
        for scale in feature_modules
    }
    return PlanarDepthNet(net, heads, feature_modules)


class IntrinsicsBoundNet(nn.Module):
    """A :class:`PlanarDepthNet` called as ``net(image) -> depth``, with rays from a bound K.

    Frameworks call their depth network with the image alone (``depth = depth_net(img)``, e.g. in
    photometric losses for every frame), but PlanarHead needs the rays of each pixel. Bind the
    batch's intrinsics around such code; every call inside the block builds the rays from them at
    the image's resolution and is recorded, so the caller can pick the head outputs it needs::

        net = pp.IntrinsicsBoundNet(pp.wrap_depth_net(depth_net, {0: "decoder.conv0"}, in_channels=16))
        with net.bind(K) as calls:          # K (B, 3, 3) in pixels at the images' resolution
            loss = framework_loss(net)      # calls net(tgt), net(ref), ...
        image, outputs = calls[0]           # the input and {scale: head dict} of the first call

    Args:
        planar: the wrapped network (:func:`wrap_depth_net`).
        scale: the scale whose ``"depth"`` ``forward`` returns (0: the finest).
        intrinsics: K (3, 3) or (B, 3, 3) used when no K is bound (e.g. validation batches that carry
            none), or None: calling without a bound K is then an error.

    Example:
        >>> net = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.ELU(), nn.Conv2d(8, 1, 1))
        >>> bound = IntrinsicsBoundNet(wrap_depth_net(net, {0: "1"}, in_channels=8))
        >>> K = torch.tensor([[[10.0, 0, 4], [0, 10.0, 3], [0, 0, 1]]])
        >>> with bound.bind(K) as calls:
        ...     depth = bound(torch.rand(1, 3, 6, 8))
        >>> depth.shape, sorted(calls[0][1][0])
        (torch.Size([1, 1, 6, 8]), ['coeff', 'depth', 'disp', 'normal', 'raw'])
    """

    def __init__(self, planar: PlanarDepthNet, scale: int = 0, intrinsics: torch.Tensor | None = None) -> None:
        super().__init__()
        if not isinstance(planar, PlanarDepthNet):
            raise ValueError(f"planar must be a PlanarDepthNet (from wrap_depth_net), got {type(planar).__name__}")
        if str(scale) not in planar.heads:
            raise ValueError(f"scale {scale} has no PlanarHead; the network has scales {sorted(planar.feature_modules)}")
        self.planar = planar
        self.scale = int(scale)
        self.intrinsics = None if intrinsics is None else check_intrinsics(intrinsics)
        self._K: torch.Tensor | None = None
        self._calls: list | None = None

    @contextmanager
    def bind(self, K: torch.Tensor | None) -> Iterator[list]:
        """Use ``K`` (B, 3, 3) or (3, 3) for the calls in the block (None: the default ``intrinsics``).

        Yields the list that receives ``(image, {scale: head dict})`` for every call in the block.
        """
        if self._calls is not None:
            raise RuntimeError("IntrinsicsBoundNet.bind blocks cannot be nested")
        self._K = None if K is None else check_intrinsics(K)
        self._calls = calls = []
        try:
            yield calls
        finally:
            self._K = self._calls = None

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        check_tensor(image, "image", 4, channels=3)
        K = self._K if self._K is not None else self.intrinsics
        if K is None:
            raise ValueError(
                "IntrinsicsBoundNet needs intrinsics: call it inside `with net.bind(K):` or give intrinsics= (3, 3)"
            )
        outputs = self.planar(image, pixel_rays(K.to(image.device, image.dtype), *image.shape[-2:]))
        if self._calls is not None:
            self._calls.append((image, outputs))
        return outputs[self.scale]["depth"]
