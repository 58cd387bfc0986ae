"""The Table 3 ablation on the synthetic benchmark (same code as ``plnet ablate``).

Trains rows b, d, e, f, h, j, l of PLNet's Table 3 with one budget, evaluates them on the held-out
synthetic rooms with the pseudo and the exact instances, prints the tables and writes
``benchmarks/results/ablation_synthetic.{json,md}`` and ``ablation_synthetic_points.png``.
All options are those of ``plnet ablate --help``. The committed run (7 rows x 4 seeds = 28 runs of
800 steps, with the ground-truth camera motion and a 400-step warm-up of L_pc and L_lc)::

    python benchmarks/ablation.py --camera handheld --pose gt --disparity-range 0.5 20 --prior-warmup 400 --steps 800 --seeds 0 1 2 3

See docs/experiments.md for the committed runs and their exact commands.
"""

import argparse
import shlex
import sys

from plnet_plugin.experiments import ablate_cli

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ablate_cli.add_arguments(parser)
    args = parser.parse_args()
    args.command_line = shlex.join(["python", *sys.argv])
    sys.exit(ablate_cli.main(args))
