"""The Table 3 ablation on the synthetic benchmark (same code as ``plnet ablate``).

Trains rows b, d, e, f, h, j, l of PLNet's Table 3 with one budget, evaluates them on the held-out
synthetic rooms with the pseudo and the exact instances, prints the tables and writes
``benchmarks/results/ablation_synthetic.{json,md}`` and ``ablation_synthetic_points.png``.
All options are those of ``plnet ablate --help``. The committed run (14 runs of 800 steps on
anti-aliased frames, about 50 min on 2 cores as two single-threaded processes sharing ``--work``)::

    python benchmarks/ablation.py --pose gt --disparity-range 0.5 20 --steps 800 --seeds 0 1

See docs/experiments.md for the committed runs and their exact commands.
"""

import argparse
import sys

from plnet_plugin.evaluation import ablation

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ablation.add_arguments(parser)
    sys.exit(ablation.main(parser.parse_args()))
