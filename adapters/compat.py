"""torchvision behaviour that adapted frameworks written for older versions expect."""

from __future__ import annotations


def resnet_weights() -> dict:
    """torchvision's ResNet ImageNet weight enums by builder name (``"resnet18"`` .. ``"resnet152"``)."""
    from torchvision.models import resnet

    return {
        "resnet18": resnet.ResNet18_Weights,
        "resnet34": resnet.ResNet34_Weights,
        "resnet50": resnet.ResNet50_Weights,
        "resnet101": resnet.ResNet101_Weights,
        "resnet152": resnet.ResNet152_Weights,
    }


def shim_model_urls() -> bool:
    """Restore ``torchvision.models.resnet.model_urls`` (removed in torchvision 0.13) when missing.

    It maps each builder name to the URL of torchvision's ``IMAGENET1K_V1`` file, what Monodepth2's
    and SC-Depth's multi-image ResNet encoders read when pretrained. Nothing is downloaded here.

    Returns:
        Whether the attribute was added.
    """
    from torchvision.models import resnet

    if hasattr(resnet, "model_urls"):
        return False
    resnet.model_urls = {name: enum.IMAGENET1K_V1.url for name, enum in resnet_weights().items()}
    return True
