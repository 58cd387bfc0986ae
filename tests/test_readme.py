"""The README's Python blocks run, in order, in one namespace (as a reader would paste them)."""

import re
from pathlib import Path

import torch

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    """The contents of the ```python fences of a Markdown text, in order."""
    return re.findall(r"^```python\n(.*?)^```$", text, flags=re.M | re.S)


def test_python_blocks_are_found():
    assert python_blocks("x\n```python\na = 1\n```\n```bash\nls\n```\n```python\nb = 2\n```\n") == ["a = 1\n", "b = 2\n"]


def write_checkpoint(path: Path) -> None:
    """An untrained PLNet checkpoint where the README loads one (the README's training command writes it)."""
    from plnet_plugin.baseline.checkpoint import save_checkpoint
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.model import build_sfm_model
    from plnet_plugin.baseline.plugins import make_plugin_manager

    config = TrainConfig(method="plnet", dataset="synthetic", data=str(path.parent), out=str(path.parents[1]),
                         device="cpu").resolve()
    model = build_sfm_model(config, make_plugin_manager(config.plugins, config.entry_points))
    save_checkpoint({"config": config.to_dict(), "model": model.state_dict()}, path)


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    blocks = python_blocks(README.read_text())
    assert len(blocks) >= 3
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        for path in re.findall(r'"([\w/.-]+\.pt)"', block):
            write_checkpoint(tmp_path / path)
    namespace: dict = {}
    torch.manual_seed(0)
    for number, block in enumerate(blocks, 1):
        exec(compile(block, f"README.md python block {number}", "exec"), namespace)
        if "wrap_depth_net" in block:  # the priors' gradient reaches the wrapped network through PlanarHead
            assert namespace["net"][0].weight.grad.abs().sum() > 0
        if "load_depth_model" in block:  # depth of the loaded network at the image's own size
            depth, image = namespace["depth"], namespace["image"]
            assert depth.shape == (image.shape[0], 1, *image.shape[-2:]) and bool((depth > 0).all())
        if "PlaneConsistency" in block:
            assert namespace["depth"].grad is not None
