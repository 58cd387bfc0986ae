"""Fixtures the test modules share."""

from __future__ import annotations

from pathlib import Path

import pytest

from tiny_run import write_tiny_video


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    """A one-scene tiny video (:func:`tiny_run.write_tiny_video`), written once per test module."""
    return write_tiny_video(tmp_path_factory.mktemp("video"))
