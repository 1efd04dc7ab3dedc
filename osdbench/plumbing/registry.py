"""Component registries: configs build components by name.

    @FILTERS.register("median")
    class MedianFilter(Filter): ...

    FILTERS.build(cfg.filter)          # cfg.filter.name == "median"; other keys are keyword arguments
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any, Callable


class Registry:
    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, Callable] = {}

    def register(self, name: str):
        def deco(obj):
            if name in self._items and self._items[name] is not obj:
                raise ValueError(f"{self.kind} {name!r} is registered twice ({self._items[name]} and {obj})")
            self._items[name] = obj
            return obj

        return deco

    def names(self) -> list[str]:
        return sorted(self._items)

    def get(self, name: str) -> Callable:
        if name not in self._items:
            raise KeyError(f"unknown {self.kind} {name!r}; registered: {', '.join(self.names())}")
        return self._items[name]

    def build(self, cfg: Any, **extra):
        """Build from a mapping with a ``name`` key; the other keys are passed as keyword arguments."""
        params = dict(cfg)
        name = params.pop("name")
        params.update(extra)
        return self.get(name)(**params)

    def __contains__(self, name: str) -> bool:
        return name in self._items


def import_submodules(package: str) -> None:
    """Import every module of ``package`` so their ``@register`` decorators run."""
    pkg = importlib.import_module(package)
    for info in pkgutil.iter_modules(pkg.__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"{package}.{info.name}")


FILTERS = Registry("filter")
DYNAMICS = Registry("dynamics")
DATASETS = Registry("dataset")
