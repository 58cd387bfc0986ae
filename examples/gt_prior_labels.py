"""A plugin that gives L_pc and L_lc the synthetic set's exact labels instead of pseudo labels.

PLNet samples its 4-point and 3-point sets from Felzenszwalb superpixels and LSD lines of the RGB
frame. On the synthetic rooms about 3 % of the superpixels' pixels belong to another plane than
the rest of their region, and LSD finds under half of the true line pixels at 96x128
(``docs/experiments.md``). This plugin puts the rendered plane ids (``plane_gt``, curved surfaces 0
= no plane) and the rasterised visible 3-D segments (``line_gt``) in their place, so a run shows
what the losses do with perfect labels: an oracle control, like ``--pose gt``.

It runs before the PLNet adapter's ``plnet_prepare_sample`` (``tryfirst``); the adapter then finds
the labels present and computes none. Only ``SyntheticIndoor`` samples carry ``plane_gt`` and
``line_gt``::

    PYTHONPATH=examples plnet train --dataset synthetic --data DATA --pose gt --plugin gt_prior_labels
"""

from plnet_plugin.baseline.hookspec import hookimpl


@hookimpl(tryfirst=True)
def plnet_prepare_sample(sample, config):
    missing = [key for key in ("plane_gt", "line_gt") if key not in sample]
    if missing:
        raise ValueError(f"gt_prior_labels needs the synthetic set's ground-truth maps, the sample has no {missing}")
    sample["plane_labels"] = sample["plane_gt"].clone()
    sample["line_labels"] = sample["line_gt"].clone()
