"""ResNet encoder (torchvision ResNet-18/34/50) returning the five feature maps of Monodepth2.

Weights are never downloaded: ``pretrained`` is the path of a local ImageNet state-dict file
(e.g. torchvision's ``resnet18-f37072fd.pth``); without it the encoder trains from scratch.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torchvision
from torch import nn

#: supported depths -> torchvision constructor
RESNETS = {18: torchvision.models.resnet18, 34: torchvision.models.resnet34, 50: torchvision.models.resnet50}

#: ImageNet-style input normalisation of PLNet / Monodepth2: (x - 0.45) / 0.225
INPUT_MEAN = 0.45
INPUT_STD = 0.225


def load_pretrained_state(path: str | Path) -> dict[str, torch.Tensor]:
    """Read a local ResNet state dict (``torch.load(weights_only=True)``).

    Raises:
        FileNotFoundError: ``path`` does not exist (nothing is ever downloaded).
        ValueError: the file is not a state dict of tensors.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"pretrained weights {str(path)!r} not found; pass the path of a local ImageNet ResNet "
            "state dict (e.g. torchvision's resnet18-f37072fd.pth) or omit --pretrained to train "
            "from scratch. Weights are never downloaded."
        )
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ValueError(f"pretrained weights {str(path)!r} are not a readable state dict: {exc}") from exc
    if isinstance(state, dict) and "state_dict" in state:
        state = state["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"pretrained weights {str(path)!r} must hold a dict of tensors")
    return state


class ResnetEncoder(nn.Module):
    """Torchvision ResNet returning the feature maps at strides 2, 4, 8, 16, 32.

    Args:
        num_layers: 18 (default, as in the paper), 34 or 50.
        pretrained: path of a local ImageNet state dict, or None to train from scratch.
        num_input_images: images concatenated along channels (1 for depth, 2 for the pose net).
            With pretrained weights, the first convolution is tiled and divided by this number.

    Shapes:
        input (B, 3 * num_input_images, H, W) float in [0, 1]; output a list of five tensors,
        channels :attr:`num_ch_enc` ((64, 64, 128, 256, 512) for 18/34, (64, 256, 512, 1024, 2048)
        for 50), resolutions H/2, H/4, H/8, H/16, H/32.

    Example:
        >>> enc = ResnetEncoder(18)
        >>> [f.shape[1] for f in enc(torch.rand(1, 3, 64, 64))]
        [64, 64, 128, 256, 512]
    """

    def __init__(self, num_layers: int = 18, pretrained: str | Path | None = None, num_input_images: int = 1):
        super().__init__()
        if num_layers not in RESNETS:
            raise ValueError(f"num_layers must be one of {sorted(RESNETS)}, got {num_layers!r}")
        if int(num_input_images) < 1:
            raise ValueError(f"num_input_images must be >= 1, got {num_input_images!r}")
        self.num_input_images = int(num_input_images)
        net = RESNETS[num_layers](weights=None)
        if self.num_input_images > 1:
            net.conv1 = nn.Conv2d(3 * self.num_input_images, 64, kernel_size=7, stride=2, padding=3, bias=False)
        if pretrained is not None:
            state = load_pretrained_state(pretrained)
            if self.num_input_images > 1 and "conv1.weight" in state:
                state = dict(state)
                state["conv1.weight"] = state["conv1.weight"].repeat(1, self.num_input_images, 1, 1) / self.num_input_images
            missing, _ = net.load_state_dict(state, strict=False)
            missing = [k for k in missing if not k.startswith("fc.")]
            if missing:
                raise ValueError(
                    f"pretrained weights {str(pretrained)!r} do not fit ResNet-{num_layers}: missing {missing[:4]}"
                )
        self.conv1, self.bn1, self.relu, self.maxpool = net.conv1, net.bn1, net.relu, net.maxpool
        self.layer1, self.layer2, self.layer3, self.layer4 = net.layer1, net.layer2, net.layer3, net.layer4
        expansion = 4 if num_layers == 50 else 1
        self.num_ch_enc = (64, 64 * expansion, 128 * expansion, 256 * expansion, 512 * expansion)

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        if image.ndim != 4 or image.shape[1] != 3 * self.num_input_images:
            raise ValueError(
                f"image must be (B, {3 * self.num_input_images}, H, W), got {tuple(image.shape)}"
            )
        x = (image - INPUT_MEAN) / INPUT_STD
        f0 = self.relu(self.bn1(self.conv1(x)))
        f1 = self.layer1(self.maxpool(f0))
        f2 = self.layer2(f1)
        f3 = self.layer3(f2)
        f4 = self.layer4(f3)
        return [f0, f1, f2, f3, f4]
