"""The runnable examples in the metric and evaluation docstrings stay runnable."""

import doctest
import importlib

import pytest

MODULES = [
    "plnet_plugin.metrics",
    "plnet_plugin.metrics.depth",
    "plnet_plugin.metrics.structure",
    "plnet_plugin.metrics.pose",
    "plnet_plugin.evaluation.predict",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no docstring example"
    assert result.failed == 0
