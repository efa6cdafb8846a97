"""Damaged run stores: every case ends in an exit-2 message naming what is damaged, or in the
documented recovery (`--resume` quarantines a damaged shard and runs its trials again) — and
run.h5 is never lost, nor rewritten by a resume that fails."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.config import ExperimentConfig, load_config
from varisk_cli.errors import UserError
from varisk_cli.runner import execute
from varisk_cli.store import hdf5
from varisk_cli.store.run import RunStore

from helpers import store_snapshot, write_config


def _config(folder: Path) -> Path:
    return write_config(
        folder, name="dmg", seed=3,
        task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"]}},
        algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 12}]},
        output={"dir": str(folder / "results"), "shard_size": 2},
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    folder = tmp_path_factory.mktemp("ref")
    run = execute(load_config(_config(folder)), folder / "results" / "dmg").run_dir
    return run, store_snapshot(run)


def _copy(reference: tuple[Path, dict], tmp_path: Path) -> tuple[Path, ExperimentConfig]:
    """A copy of the reference run, and its config (the run is resumed at the copy's folder)."""
    run = tmp_path / "results" / "dmg"
    shutil.copytree(reference[0], run)
    return run, load_config(_config(reference[0].parent.parent))


def _trials(snap: dict) -> dict:
    return snap["trials"]


def _damage_shard(path: Path, how: str) -> None:
    if how == "truncated":
        path.write_bytes(path.read_bytes()[:700])
    elif how == "missing":
        path.unlink()
    elif how == "garbage":
        path.write_bytes(b"not hdf5 at all" * 50)
    elif how == "wrong_dtype":
        with h5py.File(path, "r+") as f:
            del f["trials/cost"]
            f["trials/cost"] = np.array([b"x", b"y"])
    elif how == "renumbered":
        with h5py.File(path, "r+") as f:
            f["trials/trial"][...] = f["trials/trial"][()] + 100


@pytest.mark.parametrize("how", ["truncated", "missing", "garbage", "wrong_dtype", "renumbered"])
def test_a_damaged_shard_is_quarantined_once_and_its_trials_run_again(
        reference: tuple[Path, dict], tmp_path: Path, how: str) -> None:
    run, cfg = _copy(reference, tmp_path)
    _damage_shard(run / "shards" / "shard_000002.h5", how)
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    said = "shard_000002.h5 is missing" if how == "missing" else "shard_000002.h5 is damaged"
    assert len(notes) == 1 and said in notes[0] and "from 4 on" in notes[0], notes
    quarantined = sorted(p.name for p in (run / "quarantine").iterdir())
    assert quarantined == ([] if how == "missing" else ["shard_000002.h5"]) + [f"shard_00000{k}.h5" for k in (3, 4, 5)]
    snap = store_snapshot(run)
    assert _trials(snap) == _trials(reference[1])
    assert snap["status"] == "complete"
    assert len(list((run / "shards").glob("*.h5"))) == 6
    again: list[str] = []
    execute(cfg, run, resume=True, note=again.append)  # never repeated
    assert again == [] and _trials(store_snapshot(run)) == _trials(reference[1])


@pytest.mark.parametrize("column", ["cost", "trial", "theta"])
def test_a_bad_index_column_is_named_and_resume_rebuilds_it(reference: tuple[Path, dict], tmp_path: Path,
                                                              column: str) -> None:
    run, cfg = _copy(reference, tmp_path)
    with h5py.File(run / "run.h5", "r+") as f:
        del f[f"trials/{column}"]
        f[f"trials/{column}"] = np.array(["bad"] * 12, dtype=h5py.string_dtype())
    res = CliRunner().invoke(app, ["show", str(run)])
    assert res.exit_code == 2 and f"column '{column}'" in res.output and "--resume" in res.output, res.output
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    assert any("rebuilt it from the shards" in n for n in notes)
    assert store_snapshot(run) == reference[1]


@pytest.mark.parametrize("version", ["abc", 1.5, "2x"])
def test_a_bad_schema_version_exits_2_and_changes_nothing(reference: tuple[Path, dict], tmp_path: Path,
                                                          version: object) -> None:
    run, cfg = _copy(reference, tmp_path)
    with h5py.File(run / "run.h5", "r+") as f:
        f.attrs["schema_version"] = version
    before = (run / "run.h5").read_bytes()
    for args in (["show", str(run)], ["report", str(run)], ["reselect", str(run), "--kappa", "1"]):
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 2 and "schema_version" in res.output, (args, res.output)
    with pytest.raises(UserError, match="schema_version"):
        execute(cfg, run, resume=True)
    assert (run / "run.h5").read_bytes() == before


def test_a_resume_that_fails_leaves_the_index_as_it_was(reference: tuple[Path, dict], tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    run, cfg = _copy(reference, tmp_path)
    _damage_shard(run / "shards" / "shard_000004.h5", "truncated")
    before = (run / "run.h5").read_bytes()

    def broken(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(hdf5, "write_index", broken)
    with pytest.raises(OSError, match="disk full"):
        execute(cfg, run, resume=True)
    assert (run / "run.h5").read_bytes() == before
    assert RunStore.open(run).n_trials == 12 and len(RunStore.open(run).selection_ids()) == 0


def test_orphaned_record_files_are_cleaned_by_the_next_write(reference: tuple[Path, dict], tmp_path: Path) -> None:
    run, _cfg = _copy(reference, tmp_path)
    (run / "selections").mkdir(exist_ok=True)
    (run / "selections" / "sel_000000.h5.tmp").write_bytes(b"half")
    (run / "selections" / "sel_000000.h5").write_bytes(b"renamed, never linked")
    (run / "run.h5.tmp").write_bytes(b"half an index")
    res = CliRunner().invoke(app, ["reselect", str(run), "--kappa", "1"])
    assert res.exit_code == 0, res.output
    store = RunStore.open(run)
    assert store.selection_ids() == [0] and int(store.selection(0)["id"]) == 0
    assert sorted(p.name for p in (run / "selections").iterdir()) == ["sel_000000.h5"]


def test_a_damaged_record_file_is_quarantined_and_its_step_done_again(reference: tuple[Path, dict],
                                                                     tmp_path: Path) -> None:
    run, cfg = _copy(reference, tmp_path)
    model = run / "models" / "model_000012.h5"
    model.write_bytes(model.read_bytes()[:500])
    res = CliRunner().invoke(app, ["reselect", str(run), "--kappa", "1"])
    assert res.exit_code == 2 and "model_000012.h5" in res.output and "--resume" in res.output, res.output
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    assert notes == [f"models/model_000012.h5 does not read; moved it to {run / 'quarantine'}"]
    assert (run / "quarantine" / "model_000012.h5").exists()
    assert store_snapshot(run) == reference[1]
