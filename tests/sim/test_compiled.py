"""The compiled episode loop (`varisk_cli.sim.compiled`; fixed, spline and exponential arms) gives the per-step reference's and the numpy
engine's results bit for bit, is really used for the controllers it covers, and hands the episodes
it cannot finish back to the numpy engine."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from varisk_cli.sim import compiled, engine
from varisk_cli.sim.arms import HoldArms
from varisk_cli.sim.engine import BatchResult, simulate_batch, simulate_reference
from varisk_cli.sim.params import UbotParams
from varisk_cli.sim.policy_controllers import ExponentialArms, SplineArms

P = UbotParams()
DIRECTION = [-1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0]
#: a recovering policy, a gamble, one that drives the lateral joints longest
THETAS = np.array([[4.0, 4.0, 15.0], [1.0, 1.0, 1.0], [10.0, 3.0, 7.0]])


def rngs(seeds: list[int]) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in seeds]


def assert_same(a: BatchResult, b: BatchResult) -> None:
    for name in BatchResult.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if name in ("warning", "extras"):
            assert x == y, name
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)


def numpy_engine(monkeypatch: pytest.MonkeyPatch, *args: object, **kw: object) -> BatchResult:
    with monkeypatch.context() as mp:
        mp.setenv("VARISK_SIM_JIT", "0")
        return simulate_batch(*args, **kw)  # type: ignore[arg-type]


@pytest.fixture
def no_numpy_ticks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail if the numpy engine's control tick runs: the compiled loop must carry the episode."""
    def refuse(*_: object) -> None:
        raise AssertionError("the numpy engine ran a control tick")

    monkeypatch.setattr(engine._Loop, "controls", refuse)


@pytest.mark.parametrize("momentum", [0.0, 6.7, 9.1, 14.0])
def test_hold_arms_equal_the_reference(momentum: float, request: pytest.FixtureRequest) -> None:
    slow = simulate_reference(P, HoldArms(P), momentum, rngs([1, 2]), 1.5)
    request.getfixturevalue("no_numpy_ticks")
    assert_same(simulate_batch(P, HoldArms(P), momentum, rngs([1, 2]), 1.5), slow)


@pytest.mark.parametrize("momentum", [6.7, 9.1, 14.0])
def test_exponential_arms_equal_the_reference(momentum: float) -> None:
    ctl = ExponentialArms(THETAS, P, DIRECTION, 0.25)
    fast = simulate_batch(P, ctl, momentum, rngs([3, 4, 5]), 2.0, record_hz=200.0)
    slow = simulate_reference(P, ctl, momentum, rngs([3, 4, 5]), 2.0, record_hz=200.0)
    assert_same(fast, slow)
    if momentum == 14.0:  # the falls are in it: energy after the failure counted
        assert fast.failed.all() and (fast.energy_after_failure > 0).all()
    else:
        assert np.isfinite(fast.impact_time).all()


#: spline policies: an early fast swing, a slow one, both arms back early, the thesis' θ_low
SPLINES = np.array([[-0.5, 0.5, 0.15, 0.3], [0.0, 0.0, 0.5, 1.0], [-0.3, -0.3, 0.2, 0.4], [-0.681, 0.681, 0.174, 1.5]])


@pytest.mark.parametrize("momentum", [5.6, 7.7, 12.0])
@pytest.mark.parametrize("nominal", [[0.0, 0.0], [0.2, -0.4]])
def test_spline_arms_equal_the_reference(momentum: float, nominal: list[float], request: pytest.FixtureRequest) -> None:
    ctl = SplineArms(SPLINES, P, nominal)
    slow = simulate_reference(P, ctl, momentum, rngs([1, 2, 3, 4]), 1.5)
    request.getfixturevalue("no_numpy_ticks")
    assert_same(simulate_batch(P, ctl, momentum, rngs([1, 2, 3, 4]), 1.5), slow)


def test_compiled_loop_runs_the_episodes_and_equals_the_numpy_engine(
        monkeypatch: pytest.MonkeyPatch) -> None:
    ctl = ExponentialArms(THETAS, P, DIRECTION, 0.25)
    moms = [9.1, 6.7, 12.0]
    slow = numpy_engine(monkeypatch, P, ctl, moms, rngs([7, 8, 9]), 1.5, nthread=2)

    def refuse(*_: object) -> None:
        raise AssertionError("the numpy engine ran a control tick")

    monkeypatch.setattr(engine._Loop, "controls", refuse)
    for nthread in (1, 2):
        assert_same(simulate_batch(P, ctl, moms, rngs([7, 8, 9]), 1.5, nthread=nthread), slow)


def test_generators_advance_as_in_the_numpy_engine(monkeypatch: pytest.MonkeyPatch) -> None:
    ctl = HoldArms(P)
    a, b = rngs([11, 12]), rngs([11, 12])
    simulate_batch(P, ctl, 6.7, a, 0.5)
    numpy_engine(monkeypatch, P, ctl, 6.7, b, 0.5)
    assert [g.random() for g in a] == [g.random() for g in b]


def test_an_episode_alone_equals_it_in_a_batch(no_numpy_ticks: None) -> None:
    ctl = ExponentialArms(THETAS, P, DIRECTION, 0.25)
    batch = simulate_batch(P, ctl, [6.7, 9.1, 9.1], rngs([1, 2, 3]), 1.0, nthread=2)
    alone = simulate_batch(P, ctl.take(np.array([2])), [9.1], rngs([3]), 1.0)
    for name in ("pitch", "arm_q", "energy", "current"):
        np.testing.assert_array_equal(getattr(batch, name)[2], getattr(alone, name)[0], err_msg=name)


def test_non_finite_policy_is_handed_to_the_numpy_engine(monkeypatch: pytest.MonkeyPatch) -> None:
    """A NaN rate gives NaN commands once the response starts: the compiled loop stops and the numpy
    engine flags the episode as diverged, exactly as without the compiled loop."""
    thetas = np.array([[4.0, 4.0, 15.0], [np.nan, 2.0, 2.0]])
    ctl = ExponentialArms(thetas, P, DIRECTION, 0.25)
    calls: list[int] = []
    original = compiled.run_episode

    def counted(*a: object, **k: object) -> bool:
        ok = original(*a, **k)  # type: ignore[arg-type]
        calls.append(int(ok))
        return ok

    monkeypatch.setattr(compiled, "run_episode", counted)
    fast = simulate_batch(P, ctl, 6.7, rngs([1, 2]), 1.0)
    assert sorted(calls) == [0, 1]
    assert fast.diverged.tolist() == [False, True] and "non-finite control" in fast.warning[1]
    assert_same(fast, numpy_engine(monkeypatch, P, ctl, 6.7, rngs([1, 2]), 1.0))
    assert_same(fast, simulate_reference(P, ctl, 6.7, rngs([1, 2]), 1.0))


class LouderHold(HoldArms):
    """A subclass may change the commands: it must not run as a `HoldArms`."""

    def __call__(self, obs: object) -> np.ndarray:
        ref = super().__call__(obs).copy()  # type: ignore[arg-type]
        ref[:, 0, 0] = 0.3
        return ref


def test_only_the_exact_classes_are_compiled(monkeypatch: pytest.MonkeyPatch) -> None:
    assert compiled.spec_for(HoldArms(P)) is not None
    assert compiled.spec_for(ExponentialArms(THETAS, P, DIRECTION, 0.25)) is not None
    assert compiled.spec_for(SplineArms(SPLINES, P, [0.0, 0.0])) is not None
    assert compiled.spec_for(LouderHold(P)) is None
    monkeypatch.setenv("VARISK_SIM_JIT", "0")
    assert compiled.spec_for(HoldArms(P)) is None
    monkeypatch.delenv("VARISK_SIM_JIT")
    louder = simulate_batch(P, LouderHold(P), 6.7, rngs([1]), 0.8)
    assert not np.array_equal(louder.arm_q, simulate_batch(P, HoldArms(P), 6.7, rngs([1]), 0.8).arm_q)


def test_a_broken_numba_falls_back_to_the_numpy_engine(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins
    import sys

    expected = numpy_engine(monkeypatch, P, HoldArms(P), 6.7, rngs([4]), 0.5)
    real_import = builtins.__import__

    def no_numba(name: str, *args: object, **kw: object) -> object:
        if name == "numba" or name.startswith("numba."):
            raise ImportError("No module named 'numba'")
        return real_import(name, *args, **kw)  # type: ignore[arg-type]

    import varisk_cli.sim

    monkeypatch.delitem(sys.modules, "varisk_cli.sim.compiled")
    monkeypatch.delattr(varisk_cli.sim, "compiled")
    monkeypatch.setattr(builtins, "__import__", no_numba)
    monkeypatch.setattr(engine, "_COMPILED_ERROR", None)
    with pytest.warns(RuntimeWarning, match="numpy engine"):
        got = simulate_batch(P, HoldArms(P), 6.7, rngs([4]), 0.5)
    assert_same(got, expected)


def test_a_corrupt_machine_code_cache_is_compiled_afresh(tmp_path: Path) -> None:
    """An unreadable numba cache (here: garbage index files) costs a warning and a compile, not
    every rollout of the process."""
    import shutil
    import subprocess
    import sys

    import varisk_cli

    pkg = tmp_path / "varisk_cli"
    shutil.copytree(Path(varisk_cli.__file__).parent, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    code = ("import warnings, numpy as np; warnings.simplefilter('always')\n"
            "from varisk_cli.sim import UbotParams, HoldArms, simulate_batch\n"
            "p = UbotParams(); r = simulate_batch(p, HoldArms(p), 6.7, [np.random.default_rng(1)], 0.05)\n"
            "print(repr(float(r.energy[0])))")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"} | {"PYTHONPATH": str(tmp_path)}
    first = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True,
                           check=True)
    index = list((pkg / "sim" / "__pycache__").glob("compiled._episode-*.nbi"))
    assert index, "the first run cached its machine code"
    for f in index:
        f.write_bytes(b"\xad not a pickle")
    again = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert "cache could not be read" in again.stderr and again.stdout == first.stdout
