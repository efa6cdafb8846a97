"""The on-disk layout of a run (documented in docs/run-store.md). Bump SCHEMA_VERSION on any change.

::

    <run>/run.h5                      index, rewritten atomically after every shard
        attrs: schema, schema_version, varisk_version, created, name, config (YAML),
               config_hash, seed, task, algorithm, status, n_trials, provenance (JSON)
               + one attr per provenance entry (git_commit, git_dirty, python, numpy, ...)
        trials/<column>               one row per trial (see TRIAL_COLUMNS)
        rollouts/<trial>              external link → shard's /rollouts/<trial>
        models/<trial>                external link → shard's /models/<trial> (model fitted to
                                      propose the batch that starts at that trial)
        selections/<id>               external link → selections/sel_<id>.h5:/selection
        evaluations/<id>              external link → evaluations/eval_<id>.h5:/evaluation
        pending/<trial>               external link → pending/trial_<trial>.h5:/pending (an external
                                      run's proposal waiting for `varisk tell`) or, once told but
                                      not yet in a shard, pending/told_<trial>.h5:/pending
    <run>/shards/shard_<k>.h5         trials/<column> for its rows, rollouts/<trial>, models/<trial>
    <run>/models/model_<N>.h5         /model: the end-of-run fit on all N trials (linked as models/<N>)
    <run>/selections/sel_<id>.h5      /selection: attrs + rows (kappa, theta, pred_mean, pred_sd)
    <run>/evaluations/eval_<id>.h5    /evaluation: per-policy costs, terms, stats, rollouts/<p>/<j>
    <run>/pending/*.h5                /pending: θ, seed, phase, criterion, ... (+ the answer once told)
    <run>/.lock                       run lock (flock): pid, host, time, command of the one writer
    <run>/.index.lock                 index lock (flock), held around each change of run.h5
    <run>/quarantine/                 damaged shards and record files moved aside by `--resume`
    <run>/run.json                    copy of run.h5's root attributes and column names, written
                                      before each change of them (what a lost run.h5 is rebuilt from)

Checksums (schema 2): every numeric dataset has HDF5's Fletcher-32 filter (any HDF5 reader
refuses a flipped bit in it); every trials table has a CRC-32 per row (``trials/crc32``, over
every column, strings included); run.h5's root attributes, shards' and record files' groups of
attributes carry a sha256 (attribute ``sha256``). varisk checks them on every read.
"""

from __future__ import annotations

SCHEMA_NAME = "varisk-run"
SCHEMA_VERSION = 2
#: The oldest schema this varisk reads (schema 1 runs carry no checksums: read, not verified).
OLDEST_SCHEMA = 1
INDEX = "run.h5"
SHARDS = "shards"
SELECTIONS = "selections"
EVALUATIONS = "evaluations"
MODELS = "models"
PENDING = "pending"
LOCK = ".lock"
INDEX_LOCK = ".index.lock"
QUARANTINE = "quarantine"
TMP_SUFFIX = ".tmp"
SIDECAR = "run.json"
#: Attribute holding a group's sha256 (its attributes and direct datasets).
DIGEST = "sha256"
#: Dataset of a trials table holding one CRC-32 per row.
ROW_CRC = "crc32"
#: Root attribute holding the end-of-run steps done so far (JSON: step -> id or "skipped").
END_STEPS = "end_steps"
#: Root attribute of an external run: JSON ``{trial id: time handed out}`` of the trials `varisk
#: ask` handed out and `varisk tell` has not answered.
PENDING_ASKED = "pending_asked"

#: trials table: column -> (dtype, description). theta is (N, D), terms (N, K); the rest (N,).
TRIAL_COLUMNS: dict[str, tuple[str, str]] = {
    "trial": ("i8", "trial index, 0-based, in execution order"),
    "theta": ("f8", "policy parameters in physical units, columns named by attr `names`"),
    "cost": ("f8", "total cost Σ w·terms under the run's weights (NaN for a failed user function)"),
    "terms": ("f8", "cost-term integrals, columns named by attr `names`, weights in attr `weights`"),
    "failed": ("u1", "1 when the episode failed (fell, function raised, ...)"),
    "diverged": ("u1", "1 when the simulation was numerically unstable"),
    "seed": ("u8", "rollout seed: np.random.default_rng(np.random.SeedSequence(seed)) replays it"),
    "phase": ("i8", "index of the config phase that proposed it"),
    "decision": ("i8", "trial index at which the batch containing this trial was proposed"),
    "batch_size": ("i8", "size of that batch"),
    "criterion": ("str", "rule that proposed it"),
    "kappa": ("f8", "risk factor used by the rule (NaN: none)"),
    "wall_time": ("f8", "seconds of rollout time (a batch's time shared evenly)"),
    "error": ("str", "error/warning text of failed or diverged rollouts"),
    "info": ("str", "JSON: the proposal's record (e.g. RSSGD's current θ)"),
    "rollout_info": ("str", "JSON: the rollout's scalar diagnostics (e.g. momentum drawn)"),
    "shard": ("i8", "shard file number holding the rollout"),
}
