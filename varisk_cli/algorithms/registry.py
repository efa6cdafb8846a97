"""Registry of algorithms by name; a built-in algorithm's module is imported when its name is first
looked up (`varisk_cli.registry`): a VBO run never imports CMA-ES's cma."""

from __future__ import annotations

from varisk_cli.algorithms.base import Algorithm
from varisk_cli.registry import Registry

#: the built-in algorithms whose module is named otherwise
_MODULES = {"cmaes": "baselines", "mvbo": "baselines"}
_ALGORITHMS: Registry[Algorithm] = Registry("varisk_cli.algorithms", {"base", "registry"}, _MODULES)


def register_algorithm(cls: type[Algorithm]) -> type[Algorithm]:
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    return _ALGORITHMS.add(cls.name, cls)


def algorithm_names() -> list[str]:
    """Every algorithm's name (imports every algorithm module)."""
    return _ALGORITHMS.names()


def has_algorithm(name: str) -> bool:
    """Whether ``name`` is an algorithm (imports at most its own module, unless it is unknown)."""
    return name in _ALGORITHMS


def get_algorithm_class(name: str) -> type[Algorithm]:
    return _ALGORITHMS.get(name)
