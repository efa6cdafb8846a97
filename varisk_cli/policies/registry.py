"""Registry of policy parameterizations by kind name; a built-in kind's module is imported when
its name is first looked up (`varisk_cli.registry`)."""

from __future__ import annotations

from varisk_cli.policies.base import Policy
from varisk_cli.registry import Registry

_POLICIES: Registry[Policy] = Registry("varisk_cli.policies", {"base", "registry"})


def register_policy(cls: type[Policy]) -> type[Policy]:
    """Class decorator: make a parameterization available under ``cls.kind``."""
    if not cls.kind:
        raise ValueError(f"{cls.__name__} has no kind")
    return _POLICIES.add(cls.kind, cls)


def policy_kinds() -> list[str]:
    """Every policy kind (imports every policy module)."""
    return _POLICIES.names()


def has_policy(kind: str) -> bool:
    """Whether ``kind`` is a policy kind (imports at most its own module, unless it is unknown)."""
    return kind in _POLICIES


def get_policy_class(kind: str) -> type[Policy]:
    return _POLICIES.get(kind)
