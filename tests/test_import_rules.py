"""The import rules of docs/architecture.md hold: each layer imports only the layers below it, and
no library module imports a command-line module."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: source folder -> package it is installed as
PACKAGES = {ROOT / "plnet_plugin": "plnet_plugin", ROOT / "adapters": "plnet_plugin.adapters"}

#: layer -> the layers it may import (its own included). A module's layer is its sub-package of
#: ``plnet_plugin`` (``plnet_plugin.data.sequence``: data); the modules outside these sub-packages,
#: ``losses/``, ``priors/`` and ``metrics/`` are the core.
ALLOWED = {
    "core": {"core"},
    "data": {"core", "data"},
    "baseline": {"core", "data", "baseline"},
    "evaluation": {"core", "data", "baseline", "evaluation"},
    "experiments": {"core", "data", "baseline", "evaluation", "experiments"},
    "adapters": {"core", "data", "baseline", "evaluation", "experiments", "adapters"},
}


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ALLOWED else "core"


def is_command_line(module: str) -> bool:
    """The command-line modules: ``plnet``'s entry point, the sub-commands and their argument types."""
    leaf = module.rsplit(".", 1)[-1]
    return leaf in ("cli", "__main__", "arguments") or leaf.endswith("_cli")


def module_name(path: Path) -> str:
    for folder, package in PACKAGES.items():
        if folder in path.parents:
            parts = [package, *path.relative_to(folder).with_suffix("").parts]
            return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    raise ValueError(path)


def imports(path: Path) -> set[str]:
    """Every ``plnet_plugin`` module ``path`` imports, at module level or inside a function."""
    module = module_name(path)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found.add(base)
    return {name for name in found if name == "plnet_plugin" or name.startswith("plnet_plugin.")}


def sources() -> list[Path]:
    return sorted(path for folder in PACKAGES for path in folder.rglob("*.py"))


def forbidden_edges(files: list[Path]) -> list[str]:
    edges = []
    for path in files:
        source = module_name(path)
        for target in imports(path):
            if is_command_line(source):
                continue
            if is_command_line(target):
                edges.append(f"{source} -> {target} (a library module imports the command line)")
            elif layer(target) not in ALLOWED[layer(source)]:
                edges.append(f"{source} -> {target} ({layer(source)} may not import {layer(target)})")
    return edges


def test_every_import_follows_the_layers():
    assert forbidden_edges(sources()) == []


@pytest.mark.parametrize(
    ("module", "line"),
    [
        ("priors/fake.py", "from plnet_plugin.data.sequence import SequenceDataset"),
        ("losses/fake.py", "from plnet_plugin.baseline import trainer"),
        ("evaluation/fake.py", "def f():\n    from plnet_plugin.cli import main"),
        ("baseline/fake.py", "from plnet_plugin.adapters import plnet"),
        ("data/fake.py", "from ..experiments import demo"),
    ],
)
def test_a_forbidden_import_is_found(tmp_path, monkeypatch, module, line):
    path = tmp_path / "plnet_plugin" / module
    path.parent.mkdir(parents=True)
    path.write_text(line + "\n")
    monkeypatch.setitem(PACKAGES, tmp_path / "plnet_plugin", "plnet_plugin")
    assert len(forbidden_edges([path])) == 1


def test_command_line_modules_are_known():
    names = {module_name(path) for path in sources()}
    assert {"plnet_plugin.cli", "plnet_plugin.baseline.cli", "plnet_plugin.evaluation.eval_cli",
            "plnet_plugin.priors.priors_cli", "plnet_plugin.arguments"} <= names
    assert all(is_command_line(name) for name in names if name.endswith(("_cli", ".cli")))
    assert layer("plnet_plugin.images") == layer("plnet_plugin.priors.cache") == "core"
    assert layer("plnet_plugin.data") == layer("plnet_plugin.data.synthetic.render") == "data"


def test_lazy_exports_are_written_once():
    """Packages serve lazy names through :func:`plnet_plugin.lazy.lazy_exports`, never their own
    module-level ``__getattr__``."""
    own = [module_name(path) for path in sources()
           if any(isinstance(node, ast.FunctionDef) and node.name == "__getattr__"
                  for node in ast.parse(path.read_text()).body)]
    assert own == []
