"""Registry of algorithms by name."""

from __future__ import annotations

import importlib
import pkgutil

from varisk_cli.algorithms.base import Algorithm

_ALGORITHMS: dict[str, type[Algorithm]] = {}


def register_algorithm(cls: type[Algorithm]) -> type[Algorithm]:
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    _ALGORITHMS[cls.name] = cls
    return cls


def _load_builtin() -> None:
    import varisk_cli.algorithms as pkg

    for mod in pkgutil.iter_modules(pkg.__path__):
        if mod.name not in {"base", "registry"}:
            importlib.import_module(f"varisk_cli.algorithms.{mod.name}")


def algorithm_names() -> list[str]:
    _load_builtin()
    return sorted(_ALGORITHMS)


def get_algorithm_class(name: str) -> type[Algorithm]:
    _load_builtin()
    return _ALGORITHMS[name]
