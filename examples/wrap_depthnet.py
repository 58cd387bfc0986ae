"""The first way in: put PlanarHead on an existing depth network and add PLNet's losses.

``MyDepthNet`` stands for your network: a ResNet-18 encoder and a Monodepth2-style decoder
(reflection-padded 3x3 convs + ELU, nearest upsampling, skip connections, a sigmoid disparity
output per scale). ``pp.wrap_depth_net`` hooks PlanarHead onto the decoder's last feature layer
of each scale; the network is not edited and its sigmoid outputs are not used.

The training loop below fits one synthetic frame. Its data term is a stand-in for your
framework's own loss (an L1 on log depth against the generator's exact depth, so the example needs
no second view); PLNet's three priors are added with the paper's weights. Run::

    python examples/wrap_depthnet.py --steps 30
"""

from __future__ import annotations

import argparse

import torch
import torchvision
from torch import nn

import plnet_plugin as pp
from plnet_plugin.data import SyntheticScene


def conv_elu(in_channels: int, out_channels: int) -> nn.Sequential:
    return nn.Sequential(nn.ReflectionPad2d(1), nn.Conv2d(in_channels, out_channels, 3), nn.ELU(inplace=True))


class Decoder(nn.Module):
    """Monodepth2-style decoder over ResNet features (64, 64, 128, 256, 512 channels)."""

    def __init__(self, encoder_channels=(64, 64, 128, 256, 512), channels=(16, 32, 64, 128, 256)):
        super().__init__()
        self.upconv = nn.ModuleList()
        self.iconv = nn.ModuleList()
        self.dispconv = nn.ModuleList()
        previous = encoder_channels[-1]
        for i in range(4, -1, -1):
            skip = encoder_channels[i - 1] if i > 0 else 0
            self.upconv.append(conv_elu(previous, channels[i]))
            self.iconv.append(conv_elu(channels[i] + skip, channels[i]))
            self.dispconv.append(nn.Conv2d(channels[i], 1, 3, padding=1))
            previous = channels[i]

    def forward(self, features):
        x = features[-1]
        disps = {}
        for step, i in enumerate(range(4, -1, -1)):
            x = nn.functional.interpolate(self.upconv[step](x), scale_factor=2, mode="nearest")
            if i > 0:
                x = torch.cat([x, features[i - 1]], dim=1)
            x = self.iconv[step](x)
            if i < 4:
                disps[i] = torch.sigmoid(self.dispconv[step](x))
        return disps


class MyDepthNet(nn.Module):
    def __init__(self):
        super().__init__()
        resnet = torchvision.models.resnet18(weights=None)
        self.stem = nn.Sequential(resnet.conv1, resnet.bn1, resnet.relu)
        self.pool = resnet.maxpool
        self.layers = nn.ModuleList([resnet.layer1, resnet.layer2, resnet.layer3, resnet.layer4])
        self.decoder = Decoder()

    def forward(self, image):
        x = self.stem((image - 0.45) / 0.225)
        features = [x]
        x = self.pool(x)
        for layer in self.layers:
            x = layer(x)
            features.append(x)
        return self.decoder(features)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description="PlanarHead on an existing depth network")
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--height", type=int, default=96, help="a multiple of 32 (five stride-2 stages)")
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    device = torch.device(args.device)

    # the decoder's iconv layers run in the order of scales 4..0; index 1..4 are scales 3..0
    feature_modules = {scale: f"decoder.iconv.{4 - scale}" for scale in range(4)}
    model = pp.wrap_depth_net(MyDepthNet(), feature_modules, in_channels={0: 16, 1: 32, 2: 64, 3: 128}).to(device)

    frame = SyntheticScene(seed=0, height=args.height, width=args.width, num_frames=1).render(0)
    image = torch.as_tensor(frame["rgb"]).permute(2, 0, 1).float().div(255).unsqueeze(0).to(device)
    gt_depth = torch.as_tensor(frame["depth"]).view(1, 1, args.height, args.width).to(device)
    K = torch.as_tensor(frame["K"], dtype=torch.float32).unsqueeze(0).to(device)
    rays = pp.pixel_rays(K, args.height, args.width)

    sampler = pp.PriorMaskSampler()
    plane_labels, line_labels = sampler.batch_labels(image)
    smoothness, planes, lines = pp.PlanarSmoothness(), pp.PlaneConsistency(), pp.LineConsistency()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    generator = torch.Generator(device=device).manual_seed(0)
    history = []
    for step in range(args.steps):
        outputs = model(image, rays)
        data_term = sum(
            (torch.log(out["depth"]) - torch.log(nn.functional.interpolate(gt_depth, size=out["depth"].shape[-2:])))
            .abs()
            .mean()
            for out in outputs.values()
        ) / len(outputs)
        full = outputs[0]
        points = pp.backproject(full["depth"], rays)
        keys = sampler.keysets(plane_labels, line_labels, generator)
        l_cos = smoothness(full["coeff"], image)
        l_pc = planes(points, keysets=keys["plane"])
        l_lc = lines(points, keysets=keys["line"])
        loss = data_term + 0.2 * l_cos + 2.0 * l_pc + 0.5 * l_lc
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        history.append({"step": step, "loss": loss.item(), "data": data_term.item(), "L_cos": l_cos.item(),
                        "L_pc": l_pc.item(), "L_lc": l_lc.item()})
        if step % 5 == 0 or step == args.steps - 1:
            row = history[-1]
            print(" ".join(f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
    return {"history": history}


if __name__ == "__main__":
    main()
