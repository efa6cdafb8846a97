"""Name → class registries of the built-in tasks, algorithms and policies, importing only what is used.

A built-in registers itself with a class decorator when its module is imported. Looking a name up
imports just the module that defines it — the module named like it, or the one `Registry.modules`
names — so running a VBO config on the uBot does not import CMA-ES (cma pulls in matplotlib's
pyplot) or the bracing task's damage model (scipy.stats): together ~0.9 s of every such command.
Listing the names (an unknown name's error message, `varisk tasks`) imports every module of the
package. An entry missing from `modules` costs time, never correctness: the lookup then imports
the whole package (tests/test_registry.py checks that each built-in name loads its module alone).

Stdlib only: every layer may import it.
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
from collections.abc import Mapping
from typing import Generic, TypeVar

T = TypeVar("T")


class Registry(Generic[T]):
    """Classes of one kind by name, for the modules of ``package``.

    Args:
        package: dotted name of the package whose modules hold the built-ins.
        skip: its modules that register nothing (the base classes, the registry glue).
        modules: name → module (within ``package``) for the names whose module is named otherwise.
    """

    def __init__(self, package: str, skip: set[str], modules: Mapping[str, str] | None = None) -> None:
        self.package = package
        self.skip = set(skip)
        self.modules = dict(modules or {})
        self._classes: dict[str, type[T]] = {}
        self._all_loaded = False

    def add(self, name: str, cls: type[T]) -> type[T]:
        self._classes[name] = cls
        return cls

    def get(self, name: str) -> type[T]:
        """The class registered as ``name``; KeyError if there is none."""
        if name not in self._classes:
            self._load_for(name)
        return self._classes[name]

    def __contains__(self, name: object) -> bool:
        if not isinstance(name, str):
            return False
        if name not in self._classes:
            self._load_for(name)
        return name in self._classes

    def names(self) -> list[str]:
        """Every registered name, sorted (imports every module of the package)."""
        self._load_all()
        return sorted(self._classes)

    def _load_for(self, name: str) -> None:
        module = self.modules.get(name, name)
        if module.isidentifier() and module not in self.skip and not module.startswith("_"):
            full = f"{self.package}.{module}"
            if importlib.util.find_spec(full) is not None:
                importlib.import_module(full)
        if name not in self._classes:
            self._load_all()

    def _load_all(self) -> None:
        if self._all_loaded:
            return
        pkg = importlib.import_module(self.package)
        for mod in pkgutil.iter_modules(pkg.__path__):
            if mod.name not in self.skip and not mod.name.startswith("_"):
                importlib.import_module(f"{self.package}.{mod.name}")
        self._all_loaded = True
