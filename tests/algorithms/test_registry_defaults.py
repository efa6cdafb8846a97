"""Every registered algorithm runs every phase criterion it documents, with its documented defaults."""

from __future__ import annotations

import numpy as np
import pytest
from algo_harness import drive, phases

from varisk_cli.algorithms.registry import algorithm_names, get_algorithm_class


def bowl(theta, rng):
    return float(np.sum((theta - 0.3) ** 2) + 0.05 * rng.standard_normal())


@pytest.mark.parametrize("name", algorithm_names())
def test_defaults_run_and_stay_feasible(name, ordered):
    cls = get_algorithm_class(name)
    settings = {k: v[0] for k, v in cls.settings_doc.items()}
    if "model" in settings:
        settings["model"] = {"kind": "gp", "restarts": 1}
    if "starts" in settings:
        settings["starts"] = 4
    specs = []
    for crit, doc in cls.phase_doc.items():
        ps = {k: v[0] for k, v in doc.items()}
        if crit == "grid":
            ps["points"] = 3  # 6 feasible nodes of the ordered 3x3 grid
        specs.append((crit, 6, ps))
    alg = cls(ordered, settings, phases(*specs))
    hist, props, _ = drive(alg, bowl, seed=0, batch=3)
    assert len(hist) == 6 * len(specs) and len(props) == len(hist)
    assert np.all(hist.theta[:, 0] >= hist.theta[:, 1] - 1e-9)
    assert isinstance(alg.finalize(hist, np.random.default_rng(0)), list)
