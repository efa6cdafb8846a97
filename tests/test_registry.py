"""The registries import only the module of the name looked up (`varisk_cli.registry`)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from varisk_cli.algorithms import registry as algorithms
from varisk_cli.policies import registry as policies
from varisk_cli.registry import Registry
from varisk_cli.tasks import registry as tasks

from helpers import REPO


@pytest.mark.parametrize("reg", [tasks._TASKS, algorithms._ALGORITHMS, policies._POLICIES],
                         ids=["tasks", "algorithms", "policies"])
def test_every_builtin_name_is_found_in_its_own_module(reg: Registry[object]) -> None:
    """A lookup imports ``package.modules.get(name, name)``: that must be where the class lives, or
    the lookup falls back to importing the whole package."""
    names = reg.names()
    assert names
    for name in names:
        expected = f"{reg.package}.{reg.modules.get(name, name)}"
        assert reg.get(name).__module__ == expected, name
    assert set(reg.modules) <= set(names), "a module hint for a name nothing registers"


def test_an_unknown_name_is_not_found_and_the_names_are_listed() -> None:
    assert not tasks.has_task("no_such_task") and "ubot_variable_risk" in tasks.task_names()
    with pytest.raises(KeyError):
        algorithms.get_algorithm_class("../bo")
    assert not policies.has_policy("base") and not policies.has_policy("registry")


def test_a_vbo_ubot_config_imports_neither_cma_nor_the_bracing_task() -> None:
    code = ("import sys; from varisk_cli.config import load_config; "
            "load_config('configs/ubot_variable_risk.yaml'); "
            "print(' '.join(m for m in ('cma', 'varisk_cli.tasks.ubot_brace', 'varisk_cli.sim.brace', "
            "'varisk_cli.algorithms.baselines', 'varisk_cli.tasks.ubot_lift') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
