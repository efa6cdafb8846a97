"""Extending a finished run (issue 14) meets the end-of-run step markers and locks (issue 12): the
extension clears the markers in the same index swap that records it, so the four end-of-run steps
are done again on the larger data — each exactly once, and finished by `--resume` after a crash at
any instant of the extension, ending with the store of an uninterrupted extension."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from varisk_cli.config import load_config
from varisk_cli.runner import execute
from varisk_cli.store import hdf5
from varisk_cli.store.run import RunStore

from helpers import CommitCrasher, Crash, store_snapshot, write_config

STEPS = {"model", "final", "selection", "evaluation"}


def _config(folder: Path) -> Path:
    return write_config(
        folder, name="ext", seed=3,
        task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"]}},
        algorithm={"name": "bo", "model": {"kind": "gp", "restarts": 1}, "starts": 3,
                   "phases": [{"criterion": "random", "trials": 4}, {"criterion": "ei", "trials": 2}]},
        evaluation={"kappas": [1.0], "repeats": 3},
        output={"dir": str(folder / "results"), "shard_size": 2},
    )


def test_an_extension_redoes_the_end_steps_once_and_a_crash_in_it_is_resumed(tmp_path: Path,
                                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    base = tmp_path / "base"
    base.mkdir()
    path = _config(base)
    small, big = load_config(path), load_config(path, ["algorithm.phases.1.trials=4"])
    execute(small, base / "results" / "ext")
    before = RunStore.open(base / "results" / "ext")
    assert before.attrs["status"] == "complete" and set(before.end_steps()) == STEPS
    old_steps = before.end_steps()

    ref = tmp_path / "ref"
    shutil.copytree(base, ref)
    run = ref / "results" / "ext"
    real_commit = hdf5._commit
    crasher = CommitCrasher(real_commit)
    calls = crasher.calls
    monkeypatch.setattr(hdf5, "_commit", crasher.counting)
    result = execute(big, run, resume=True)
    monkeypatch.setattr(hdf5, "_commit", real_commit)
    assert result.extended_from == 6 and result.n_trials == 8
    reference = store_snapshot(run)
    store = RunStore.open(run)
    assert reference["status"] == "complete" and set(reference["end_steps"]) == STEPS
    # every step was done again on the 8 trials, next to the old results
    assert reference["end_steps"]["model"] == 8
    for step in ("selection", "evaluation"):
        assert reference["end_steps"][step] > old_steps[step]
    assert int(store.selection(reference["end_steps"]["selection"])["n_data"]) == 8
    assert len(reference["evaluations"]) == 2
    assert json.loads(store.attrs["extensions"])[-1]["end_steps_before"] == old_steps
    # the first new decision's snapshot took the models/6 link; the old end-of-run fit's file stays
    assert 6 in reference["models"] and "model_000006.h5" in reference["files"]["models"]
    # a second resume finds the extended run complete and does nothing
    again = execute(big, run, resume=True)
    assert again.selections == [] and again.extended_from is None and store_snapshot(run) == reference


    # commit 1 is the resume's index rebuild, 2 the extension record, then trials and end steps
    for k, when in [*((k, "before") for k in range(1, len(calls) + 1)), (len(calls), "after")]:
        work = tmp_path / f"c{k}{when}"
        shutil.copytree(base, work)
        wrun = work / "results" / "ext"
        monkeypatch.setattr(hdf5, "_commit", crasher.at(k, when))
        with pytest.raises(Crash):
            execute(big, wrun, resume=True)
        monkeypatch.setattr(hdf5, "_commit", real_commit)
        RunStore.open(wrun)  # readable after the crash
        execute(big, wrun, resume=True)
        assert store_snapshot(wrun) == reference, f"crash {when} commit {k} of the extension ({calls[k - 1].name})"
