"""PyInstaller runtime hook: stand-ins for optional modules that were left out of the bundle.

``import open3d`` imports ``open3d.visualization.draw_plotly`` (plotly, dash) and ``open3d.ml`` (Open3D-ML, which
pulls pandas and friends) unconditionally, though PAAK Studio uses neither. The bundle excludes them; this hook
registers a finder placed *last* on ``sys.meta_path`` that yields an empty stand-in module for those names only when
the real module is missing. Using anything from a stand-in raises ImportError with a clear message.
"""

import importlib.abc
import importlib.machinery
import sys
import types

_STUBBED = ("plotly", "dash", "open3d.ml", "open3d._ml3d")


class _Missing:
    def __init__(self, name):
        self._name = name

    def __getattr__(self, attribute):
        if attribute.startswith("__"):
            raise AttributeError(attribute)
        return _Missing(f"{self._name}.{attribute}")

    def __call__(self, *args, **kwargs):
        raise ImportError(f"{self._name} is not included in the PAAK Studio bundle")


class _StubModule(types.ModuleType):
    def __getattr__(self, attribute):
        if attribute.startswith("__"):
            raise AttributeError(attribute)
        return _Missing(f"{self.__name__}.{attribute}")


class _StubFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if any(fullname == name or fullname.startswith(name + ".") for name in _STUBBED):
            return importlib.machinery.ModuleSpec(fullname, self, is_package=True)
        return None

    def create_module(self, spec):
        module = _StubModule(spec.name)
        module.__path__ = []
        module.__paak_stub__ = True
        return module

    def exec_module(self, module):
        pass


sys.meta_path.append(_StubFinder())
