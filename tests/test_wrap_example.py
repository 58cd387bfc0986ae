"""examples/wrap_depthnet.py: PlanarHead on a Monodepth2-style network trains with PLNet's losses."""

import importlib.util
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "wrap_depthnet.py"


def test_wrapped_network_trains_with_priors():
    spec = importlib.util.spec_from_file_location("wrap_depthnet", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    history = module.main(["--steps", "12", "--height", "64", "--width", "64"])["history"]
    assert len(history) == 12
    assert history[-1]["loss"] < 0.9 * history[0]["loss"]
    assert history[-1]["L_cos"] < history[0]["L_cos"]
    assert all(row["L_pc"] > 0 and row["L_lc"] > 0 for row in history)  # the priors are active
