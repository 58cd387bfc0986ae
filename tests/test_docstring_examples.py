"""The runnable examples in the public docstrings stay runnable."""

import doctest
import importlib

import pytest

MODULES = [
    "plnet_plugin",
    "plnet_plugin.geometry",
    "plnet_plugin.head",
    "plnet_plugin.sampling",
    "plnet_plugin.line_sides",
    "plnet_plugin.losses.plane",
    "plnet_plugin.losses.line",
    "plnet_plugin.losses.smoothness",
    "plnet_plugin.losses.superpixel_plane",
    "plnet_plugin.priors.sampler",
    "plnet_plugin.priors.superpixels",
    "plnet_plugin.priors.lines",
    "plnet_plugin.priors.cache",
    "plnet_plugin.priors.layout",
    "plnet_plugin.metrics",
    "plnet_plugin.metrics.depth",
    "plnet_plugin.metrics.structure",
    "plnet_plugin.metrics.pose",
    "plnet_plugin.evaluation.predict",
    "plnet_plugin.baseline.sampler",
    "plnet_plugin.baseline.resume",
    "plnet_plugin.adapters.monodepth2.decoder",
    "plnet_plugin.evaluation.figures",
    "plnet_plugin.images",
    "plnet_plugin.data.options",
    "plnet_plugin.data.scene_frames",
    "plnet_plugin.data.synthetic.surfaces",
    "plnet_plugin.data.registry",
    "plnet_plugin.objective",
    "plnet_plugin.experiments.runs",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no docstring example"
    assert result.failed == 0
