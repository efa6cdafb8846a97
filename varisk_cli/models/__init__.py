"""Cost-distribution models (GP, VHGP): numpy and scipy only; fitted state is plain arrays."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from varisk_cli.errors import ModelError
from varisk_cli.models.base import Moments
from varisk_cli.models.gp import GP
from varisk_cli.models.vhgp import VHGP

Model = GP | VHGP
_KINDS: dict[str, type[GP] | type[VHGP]] = {"gp": GP, "vhgp": VHGP}

__all__ = ["GP", "VHGP", "Model", "Moments", "make_model", "model_from_state", "model_kinds", "model_settings"]


def make_model(kind: str, **settings: Any) -> Model:
    """An unfitted model of ``kind`` ("gp" or "vhgp") with the given constructor settings."""
    if kind not in _KINDS:
        raise ModelError(f"unknown model kind {kind!r}; choose one of {sorted(_KINDS)}")
    return _KINDS[kind](**settings)


def model_kinds() -> list[str]:
    """The model kinds `make_model` builds."""
    return sorted(_KINDS)


def model_settings(kind: str) -> list[str]:
    """The settings (constructor keywords) a model of ``kind`` takes, besides ``random_state``."""
    import inspect

    params = inspect.signature(_KINDS[kind].__init__).parameters
    return [n for n, p in params.items() if p.kind is p.KEYWORD_ONLY and n != "random_state"]


def model_from_state(state: Mapping[str, Any]) -> Model:
    """Rebuild a fitted model from its ``state()`` dict, dispatching on ``state["kind"]``."""
    kind = str(state.get("kind"))
    if kind not in _KINDS:
        raise ModelError(f"state has unknown model kind {kind!r}; expected one of {sorted(_KINDS)}")
    return _KINDS[kind].from_state(state)
