"""PLNet's priors in your own training loop: one ``PLNetPriors`` call per step.

Any depth network with PlanarHead on it (here a toy one through ``pp.wrap_depth_net``), any pose
network and photometric term (here the bundled baseline's); ``priors(outputs, batch)`` adds the
paper's L_cos, L_pc and L_lc. Run on the synthetic data (``plnet synth --out data/synthetic``)::

    python examples/custom_loop.py data/synthetic --steps 50
"""

import argparse

import torch
from torch import nn

import plnet_plugin as pp
from plnet_plugin.baseline.photometric import photometric_loss
from plnet_plugin.baseline.pose import PoseNet
from plnet_plugin.baseline.view_synthesis import warp_source
from plnet_plugin.data import SyntheticIndoor
from plnet_plugin.priors.sampler import PriorMaskSampler

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("data", help="dataset folder written by `plnet synth`")
parser.add_argument("--steps", type=int, default=50)
args = parser.parse_args()

H, W = 96, 128
data = SyntheticIndoor(args.data, "train", height=H, width=W, frames=3, augment=True, prepare=PriorMaskSampler())
loader = torch.utils.data.DataLoader(data, batch_size=4, shuffle=True, drop_last=True)
net = nn.Sequential(nn.Conv2d(3, 32, 3, padding=1), nn.ELU(), nn.Conv2d(32, 32, 3, padding=1), nn.ELU())
depth_net = pp.wrap_depth_net(net, {0: "3"}, in_channels=32)      # PlanarHead on the last ELU's output
pose_net = PoseNet(18)
optimizer = torch.optim.Adam([*depth_net.parameters(), *pose_net.parameters()], lr=1e-4)
priors = pp.PLNetPriors()                                          # cos 0.2, pc 2.0, lc 0.5; scale 0

step = 0
while step < args.steps:
    for sample in loader:
        K, frames, jittered = sample["K"], sample["color"], sample["color_aug"]
        outputs = depth_net(jittered[:, 0], pp.pixel_rays(K, H, W))   # {0: coeff, depth, ...}
        warped = torch.stack([
            warp_source(frames[:, i], outputs[0]["depth"], pose_net.relative(jittered[:, 0], jittered[:, i], offset > 0), K)[0]
            for i, offset in enumerate(sample["offsets"][0].tolist(), start=1)
        ], dim=1)
        batch = {"K": K, "image": frames[:, 0], "plane_labels": sample["plane_labels"], "line_labels": sample["line_labels"]}
        terms = priors(outputs, batch, step=step)
        loss = photometric_loss(frames[:, 0], warped) + terms["total"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        print(f"step {step:4d}  loss {loss.item():.4f}  " + "  ".join(f"{k} {v.item():.4f}" for k, v in terms.items()))
        step += 1
        if step == args.steps:
            break
