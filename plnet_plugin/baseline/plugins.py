"""The plugin manager: hook specs, the baseline's defaults, entry-point and ``--plugin`` plugins.

Example:
    >>> pm = make_plugin_manager(entry_points=False)
    >>> pm.get_plugin("baseline").__name__
    'plnet_plugin.baseline.defaults'
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable

import pluggy

from plnet_plugin.baseline import defaults, hookspec

#: the setuptools entry-point group plugins register in (``[project.entry-points.plnet_plugin]``)
ENTRY_POINT_GROUP = hookspec.PROJECT_NAME


def make_plugin_manager(plugins: Iterable[object | str] = (), entry_points: bool = True) -> pluggy.PluginManager:
    """A ``pluggy.PluginManager`` for project ``"plnet_plugin"``.

    Args:
        plugins: extra plugins, as importable module names (``--plugin MODULE``) or objects.
        entry_points: also load every plugin of the entry-point group ``plnet_plugin``
            (the PLNet adapter is registered there by this package).

    Raises:
        ValueError: a plugin module cannot be imported, or implements an unknown hook.
    """
    pm = pluggy.PluginManager(hookspec.PROJECT_NAME)
    pm.add_hookspecs(hookspec)
    pm.register(defaults, name="baseline")
    if entry_points:
        pm.load_setuptools_entrypoints(ENTRY_POINT_GROUP)
    for plugin in plugins:
        if isinstance(plugin, str):
            if pm.has_plugin(plugin):
                continue
            try:
                module = importlib.import_module(plugin)
            except ImportError as exc:
                raise ValueError(f"--plugin {plugin!r} cannot be imported: {exc}") from exc
            if pm.is_registered(module):
                continue
            pm.register(module, name=plugin)
        elif not pm.is_registered(plugin):
            pm.register(plugin)
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise ValueError(f"a plugin implements an unknown hook: {exc}") from exc
    return pm


def plugin_names(pm: pluggy.PluginManager) -> list[str]:
    """Names of the registered plugins, in registration order."""
    return [name for name, _ in pm.list_name_plugin()]


class PrepareSample:
    """Picklable ``prepare`` callable for datasets: runs ``plnet_prepare_sample`` on a sample.

    Args:
        config: the resolved ``TrainConfig`` passed to the hook.
        pm: the trainer's plugin manager, used in the main process.
        plugins, entry_points: how to rebuild a plugin manager after pickling (in a DataLoader
            worker process; plugin managers are not picklable), as in :func:`make_plugin_manager`.
    """

    def __init__(self, config, pm: pluggy.PluginManager | None = None, plugins: Iterable[str] = (), entry_points: bool = True):
        self.config = config
        self.plugins = [p for p in plugins if isinstance(p, str)]
        self.entry_points = entry_points
        self._pm = pm

    def __getstate__(self):
        return {"config": self.config, "plugins": self.plugins, "entry_points": self.entry_points, "_pm": None}

    def __call__(self, sample: dict) -> None:
        if self._pm is None:
            self._pm = make_plugin_manager(self.plugins, self.entry_points)
        self._pm.hook.plnet_prepare_sample(sample=sample, config=self.config)
