"""Registry of tasks by name; a built-in task's module is imported when its name is first looked up
(`varisk_cli.registry`)."""

from __future__ import annotations

from varisk_cli.registry import Registry
from varisk_cli.tasks.base import Task

#: the built-in tasks whose module is named otherwise
_MODULES = {"command": "command_task", "python": "python_task", "synthetic_local": "synthetic",
            "synthetic_two_minima": "synthetic"}
_TASKS: Registry[Task] = Registry("varisk_cli.tasks", {"base", "registry", "assets"}, _MODULES)


def register_task(cls: type[Task]) -> type[Task]:
    """Class decorator: make a task available under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    return _TASKS.add(cls.name, cls)


def task_names() -> list[str]:
    """Every task's name (imports every task module)."""
    return _TASKS.names()


def has_task(name: str) -> bool:
    """Whether ``name`` is a task (imports at most its own module, unless it is unknown)."""
    return name in _TASKS


def get_task_class(name: str) -> type[Task]:
    return _TASKS.get(name)
