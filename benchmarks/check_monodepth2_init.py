"""``--init`` against an unmodified Monodepth2 checkout: its networks' weights start the bundled one.

Builds Monodepth2's own ``ResnetEncoder`` and ``DepthDecoder`` (scales 0-3) from the checkout, moves
every weight off its initial value, saves them as Monodepth2's ``save_model`` does
(``encoder.pth`` with ``height``/``width``/``use_stereo``, ``depth.pth``), then builds ``plnet train``
runs with ``--init`` on that folder: the baseline (disparity head) and PLNet's planar head of
``--planar-param disparity``. Prints and writes the largest relative depth difference to
Monodepth2's own ``disp_to_depth`` output on one image (0 means every weight landed in its place)::

    python benchmarks/check_monodepth2_init.py --monodepth2 PATH/monodepth2 --data DATA --work WORK
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import torch


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--monodepth2", type=Path, required=True, help="an unmodified Monodepth2 checkout")
    parser.add_argument("--data", type=Path, required=True, help="a synthetic set (plnet synth), to build the runs")
    parser.add_argument("--work", type=Path, required=True, help="where the weights folder and runs go")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/monodepth2_init.json"))
    args = parser.parse_args(argv)

    from plnet_plugin.adapters import monodepth2 as md2

    sys.path.insert(0, str(args.monodepth2))
    md2.apply_compat_shims()
    import networks
    from layers import disp_to_depth

    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.trainer import Trainer

    torch.manual_seed(0)
    encoder = networks.ResnetEncoder(18, False)
    decoder = networks.DepthDecoder(encoder.num_ch_enc, range(4))
    with torch.no_grad():
        for weight in [*encoder.parameters(), *decoder.parameters()]:
            weight.add_(0.02 * torch.randn_like(weight))
    folder = args.work / "weights_0"
    folder.mkdir(parents=True, exist_ok=True)
    torch.save({**encoder.state_dict(), "height": 96, "width": 128, "use_stereo": False}, folder / "encoder.pth")
    torch.save(decoder.state_dict(), folder / "depth.pth")
    image = torch.rand(1, 3, 96, 128)
    K = torch.tensor([[[104.0, 0, 63.5], [0, 104.0, 47.5], [0, 0, 1]]])
    encoder.eval(), decoder.eval()
    with torch.no_grad():
        theirs = disp_to_depth(decoder(encoder(image))[("disp", 0)], 0.1, 10.0)[1]
    commit = subprocess.run(["git", "-C", str(args.monodepth2), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    report = {"monodepth2_commit": commit or None, "depth_range_m": [float(theirs.min()), float(theirs.max())],
              "command": "python benchmarks/check_monodepth2_init.py --monodepth2 MONODEPTH2 --data DATA --work WORK"}
    for name, extra in (("baseline", {"method": "baseline"}), ("plnet_planar_disparity",
                                                                  {"method": "plnet", "planar_param": "disparity"})):
        config = TrainConfig(data=str(args.data), init=str(folder), max_steps=1, out=str(args.work / name),
                             progress=False, device="cpu", **extra)
        model = Trainer(config, overwrite=True).model.eval()
        with torch.no_grad():
            ours = model.depth(image, K)[0]["depth"]
        report[f"max_relative_difference_{name}"] = float(((ours - theirs).abs() / theirs).max())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
