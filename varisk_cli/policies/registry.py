"""Registry of policy parameterizations by kind name."""

from __future__ import annotations

from varisk_cli.policies.base import Policy

_POLICIES: dict[str, type[Policy]] = {}


def register_policy(cls: type[Policy]) -> type[Policy]:
    """Class decorator: make a parameterization available under ``cls.kind``."""
    if not cls.kind:
        raise ValueError(f"{cls.__name__} has no kind")
    _POLICIES[cls.kind] = cls
    return cls


def policy_kinds() -> list[str]:
    _load_builtin()
    return sorted(_POLICIES)


def get_policy_class(kind: str) -> type[Policy]:
    _load_builtin()
    return _POLICIES[kind]


def _load_builtin() -> None:
    import importlib
    import pkgutil

    import varisk_cli.policies as pkg

    for mod in pkgutil.iter_modules(pkg.__path__):
        if mod.name not in {"base", "registry"}:
            importlib.import_module(f"varisk_cli.policies.{mod.name}")
