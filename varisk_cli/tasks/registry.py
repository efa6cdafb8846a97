"""Registry of tasks by name; built-in tasks are discovered from the modules of this package."""

from __future__ import annotations

import importlib
import pkgutil

from varisk_cli.tasks.base import Task

_TASKS: dict[str, type[Task]] = {}
_NOT_TASK_MODULES = {"base", "registry", "assets"}


def register_task(cls: type[Task]) -> type[Task]:
    """Class decorator: make a task available under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    _TASKS[cls.name] = cls
    return cls


def _load_builtin() -> None:
    import varisk_cli.tasks as pkg

    for mod in pkgutil.iter_modules(pkg.__path__):
        if mod.name not in _NOT_TASK_MODULES and not mod.name.startswith("_"):
            importlib.import_module(f"varisk_cli.tasks.{mod.name}")


def task_names() -> list[str]:
    _load_builtin()
    return sorted(_TASKS)


def get_task_class(name: str) -> type[Task]:
    _load_builtin()
    return _TASKS[name]
