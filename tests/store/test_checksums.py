"""Checksums, `varisk verify` and `varisk repair` (issue 26, items 1-2): a flipped bit anywhere in a
run is refused by every reader, named by `verify` and by `--resume`, and a damaged, truncated,
zeroed or missing run.h5 is rebuilt equal to the original from its shards, records and run.json."""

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
        folder, name="ck", seed=5,
        task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"]}},
        algorithm={"name": "bo", "model": {"kind": "gp", "restarts": 1}, "starts": 3,
                   "phases": [{"criterion": "random", "trials": 6}]},
        evaluation={"kappas": [1.0], "repeats": 3},
        output={"dir": str(folder / "results"), "shard_size": 2},
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    folder = tmp_path_factory.mktemp("ref")
    run = execute(load_config(_config(folder)), folder / "results" / "ck").run_dir
    return run, store_snapshot(run)


def _copy(reference: tuple[Path, dict], tmp_path: Path) -> tuple[Path, ExperimentConfig]:
    run = tmp_path / "results" / "ck"
    shutil.copytree(reference[0], run)
    return run, load_config(_config(reference[0].parent.parent))


def _flip(path: Path, dataset: str, index: int = 0, bit: int = 52) -> None:
    """Flip one bit of element ``index`` of a float64 dataset in the file's bytes (bit 52, the
    exponent's lowest: the value doubles or halves, as in the issue's 0.5858 → 1.1716)."""
    with h5py.File(path, "r") as f:
        ds = f[dataset]
        offset = ds.id.get_chunk_info(0).byte_offset if ds.chunks else ds.id.get_offset()
        assert offset is not None
        before = float(np.ravel(ds[()])[index])
    raw = bytearray(path.read_bytes())
    raw[offset + 8 * index + bit // 8] ^= 1 << (bit % 8)
    path.write_bytes(bytes(raw))
    assert before != 0.0


def _cli(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(app, list(args))
    return res.exit_code, res.output


def test_an_intact_run_verifies(reference: tuple[Path, dict]) -> None:
    code, out = _cli("verify", str(reference[0]))
    assert code == 0 and "ok (" in out, out


def test_a_flipped_cost_in_run_h5_is_refused_by_every_reader_and_repaired(reference: tuple[Path, dict],
                                                                          tmp_path: Path) -> None:
    run, cfg = _copy(reference, tmp_path)
    _flip(run / "run.h5", "trials/cost", 3)
    for args in (["show", str(run)], ["trials", str(run)], ["report", str(run), "--out", str(tmp_path / "rep")],
                 ["reselect", str(run), "--kappa", "1"], ["verify", str(run)]):
        code, out = _cli(*args)
        assert code == 2 and "run.h5" in out, (args, out)
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    assert any("run.h5 had a damaged trials table" in n and "Fletcher-32" in n for n in notes), notes
    assert store_snapshot(run) == reference[1]
    assert _cli("verify", str(run))[0] == 0


@pytest.mark.parametrize("dataset", ["trials/cost", "trials/terms"])
def test_a_flipped_bit_in_a_shard_is_found_by_verify_and_resume(reference: tuple[Path, dict], tmp_path: Path,
                                                                 dataset: str) -> None:
    run, cfg = _copy(reference, tmp_path)
    shard = run / "shards" / "shard_000001.h5"
    _flip(shard, dataset, 1)
    code, out = _cli("verify", str(run))
    assert code == 2 and "shard_000001.h5" in out, out
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)  # the run was complete: still not "nothing to do"
    assert len(notes) == 1 and "shard_000001.h5 is damaged" in notes[0] and "from 2 on" in notes[0], notes
    assert store_snapshot(run)["trials"] == reference[1]["trials"]
    assert _cli("verify", str(run))[0] == 0


def test_a_flipped_bit_in_a_rollout_series_is_refused_and_redone(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path, output={"dir": str(tmp_path / "results"), "shard_size": 2}))
    run = execute(cfg, tmp_path / "results" / "t").run_dir
    before = store_snapshot(run)
    with h5py.File(run / "shards" / "shard_000001.h5") as f:
        name = f"rollouts/3/{next(iter(f['rollouts/3']))}"
    _flip(run / "shards" / "shard_000001.h5", name, 0)
    with pytest.raises(hdf5.CorruptStore, match=r"shard_000001\.h5"):
        RunStore.open(run).rollout(3)
    assert _cli("verify", str(run))[0] == 2
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    assert len(notes) == 1 and "shard_000001.h5 is damaged" in notes[0], notes
    assert store_snapshot(run)["trials"] == before["trials"]
    assert RunStore.open(run).rollout(3)


def test_an_edit_that_keeps_fletcher_valid_is_caught_by_the_row_checksum_and_the_cost_law(
        reference: tuple[Path, dict], tmp_path: Path) -> None:
    run, _cfg = _copy(reference, tmp_path)
    with h5py.File(run / "run.h5", "r+") as f:  # h5py recomputes Fletcher-32: only varisk's checks see it
        f["trials/cost"][1] = 2 * f["trials/cost"][1]
    code, out = _cli("show", str(run))
    assert code == 2 and "checksum mismatch in trial row 1" in out, out
    with h5py.File(run / "run.h5", "r+") as f:  # the row checksum made to match: the cost law remains
        rows = {k: f[f"trials/{k}"][()] for k in f["trials"] if k != "crc32"}
        rows = {k: np.asarray([x.decode() for x in v], dtype=object) if v.dtype == object else v for k, v in rows.items()}
        f["trials/crc32"][...] = hdf5.row_crc32(rows)
    code, out = _cli("trials", str(run))
    assert code == 2 and "is not Σ w·terms" in out, out


def test_a_flipped_bit_in_a_record_file_is_refused(reference: tuple[Path, dict], tmp_path: Path) -> None:
    run, _cfg = _copy(reference, tmp_path)
    _flip(run / "evaluations" / "eval_000000.h5", "evaluation/costs", 1)
    code, out = _cli("report", str(run), "--out", str(tmp_path / "rep"))
    assert code == 2 and "eval_000000.h5" in out, out
    with pytest.raises(hdf5.CorruptStore, match=r"eval_000000\.h5"):
        RunStore.open(run).evaluation(0)
    code, out = _cli("verify", str(run))
    assert code == 2 and "eval_000000.h5" in out, out


@pytest.mark.parametrize("how", ["flipped", "links", "truncated", "zeroed", "missing"])
def test_a_damaged_run_h5_is_rebuilt_equal_by_repair(reference: tuple[Path, dict], tmp_path: Path, how: str) -> None:
    run, cfg = _copy(reference, tmp_path)
    idx = run / "run.h5"
    raw = bytearray(idx.read_bytes())
    if how == "flipped":
        _flip(idx, "trials/theta", 2)
    elif how == "links":  # bytes of the groups' link tables: h5py raises "Link iteration failed" or the like
        start = raw.find(b"shards/shard_000001.h5")
        for i in range(start - 64, start + 64):
            raw[i] ^= 0xFF
        idx.write_bytes(bytes(raw))
    elif how == "truncated":
        idx.write_bytes(bytes(raw[:len(raw) // 3]))
    elif how == "zeroed":
        idx.write_bytes(bytes(len(raw)))
    else:
        idx.unlink()
    code, out = _cli("show", str(run))
    assert code == 2 and "varisk repair" in out, out
    code, out = _cli("repair", str(run))
    assert code == 0 and "repaired" in out and "status complete" in out, out
    assert store_snapshot(run) == reference[1]
    assert RunStore.open(run).attrs["created"] == RunStore.open(reference[0]).attrs["created"]
    assert _cli("verify", str(run))[0] == 0
    execute(cfg, run, resume=True)
    assert store_snapshot(run) == reference[1]


def test_a_missing_run_h5_is_rebuilt_by_resume(reference: tuple[Path, dict], tmp_path: Path) -> None:
    run, cfg = _copy(reference, tmp_path)
    (run / "run.h5").unlink()
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    assert notes and "run.h5 was missing" in notes[0], notes
    assert store_snapshot(run) == reference[1]


def test_repair_without_run_json_of_a_lost_index_asks_for_the_config(reference: tuple[Path, dict],
                                                                      tmp_path: Path) -> None:
    run, cfg = _copy(reference, tmp_path)
    (run / "run.h5").unlink()
    (run / "run.json").unlink()
    code, out = _cli("repair", str(run))
    assert code == 2 and "--resume" in out, out
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    assert any("provenance" in n for n in notes), notes
    snap = store_snapshot(run)  # the end-of-run markers were in run.h5/run.json only: those steps are done again
    assert snap["trials"] == reference[1]["trials"] and snap["status"] == "complete"
    assert all(snap["selections"][k] == v for k, v in reference[1]["selections"].items())


def test_an_output_path_inside_the_store_is_refused(reference: tuple[Path, dict], tmp_path: Path) -> None:
    run, _cfg = _copy(reference, tmp_path)
    before = (run / "run.h5").read_bytes()
    for args in (["trials", str(run), "--csv", str(run / "run.h5"), "--force"],
                 ["trials", str(run), "--csv", str(run / "shards" / "x.csv")],
                 ["report", str(run), "--out", str(run / "selections")]):
        code, out = _cli(*args)
        assert code == 2 and "part of the run store" in out, (args, out)
    assert (run / "run.h5").read_bytes() == before
    code, out = _cli("trials", str(run), "--csv", str(run / "trials.csv"))
    assert code == 0, out


def test_an_old_schema_1_run_still_reads(reference: tuple[Path, dict], tmp_path: Path) -> None:
    """Schema 1 files carry no checksums: read, not verified (verify says so)."""
    run, _cfg = _copy(reference, tmp_path)
    for path in [run / "run.h5", *(run / "shards").iterdir(), *(run / "selections").iterdir(),
                 *(run / "evaluations").iterdir(), *(run / "models").iterdir()]:
        with h5py.File(path, "r+") as f:
            f.attrs["schema_version"] = 1
            for k in ("sha256",):
                if k in f.attrs:
                    del f.attrs[k]
            if "trials/crc32" in f:
                del f["trials/crc32"]
            if "trials" in f and "sha256" in f["trials"].attrs:
                del f["trials"].attrs["sha256"]
            for g in ("selection", "evaluation", "model"):
                if g in f and "sha256" in f[g].attrs:
                    del f[g].attrs["sha256"]
            if f.attrs.get("kind") == "varisk-shard":
                for g in f["models"].values():
                    del g.attrs["sha256"]
    (run / "run.json").unlink()
    store = RunStore.open(run)
    assert store.n_trials == 6 and store.evaluation(0)["costs"].shape == (1, 3)
    code, out = _cli("verify", str(run))
    assert code == 0 and "schema-1 run" in out, out
    with pytest.raises(UserError):
        RunStore.open(run / "nope")


def test_a_deleted_last_shard_or_evaluation_is_redone_with_a_note(reference: tuple[Path, dict], tmp_path: Path) -> None:
    run, cfg = _copy(reference, tmp_path)
    (run / "shards" / "shard_000002.h5").unlink()
    (run / "evaluations" / "eval_000000.h5").unlink()
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    assert any("shards hold 4" in n and "trials 4 to 5 will be run again" in n for n in notes), notes
    assert any("eval_000000.h5 is missing" in n for n in notes), notes
    assert store_snapshot(run)["trials"] == reference[1]["trials"]
    assert store_snapshot(run)["evaluations"] == reference[1]["evaluations"]


def test_a_moved_run_resumes_with_its_new_output_dir(reference: tuple[Path, dict], tmp_path: Path) -> None:
    moved = tmp_path / "elsewhere" / "ck"
    shutil.copytree(reference[0], moved)
    cfg = load_config(_config(reference[0].parent.parent), [f"output.dir={tmp_path / 'elsewhere'}"])
    execute(cfg, moved, resume=True)
    assert store_snapshot(moved) == reference[1]
