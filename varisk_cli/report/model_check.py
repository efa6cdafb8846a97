"""Report section: the held-out check of the run's cost model (`varisk_cli.models.check`)."""

from __future__ import annotations

import html as _html
from typing import Any

from varisk_cli.report.html import table


def section(rm: Any, name: str, summary: dict[str, Any]) -> tuple[str, str]:
    """(title, HTML) of the K-fold / leave-one-out check of ``rm.model``; fills ``summary["model_check"]``."""
    from varisk_cli.models.check import kfold_check

    try:
        chk = kfold_check(rm.model)
    except (ValueError, ArithmeticError) as exc:
        summary["model_check"] = {"note": str(exc)}
        return f"{name}: model check", f"<p>No held-out check: {_html.escape(str(exc))}.</p>"
    summary["model_check"] = chk.to_dict()
    how = "leave-one-out" if chk.folds == chk.n else f"{chk.folds}-fold"
    html = (f"<p>{how.capitalize()} check of the {rm.kind.upper()}: refitted on the other folds (warm start, "
            "no restarts) and scored on the held-out costs under its predictive (eq. 4.8).</p>")
    html += table(["held-out points", "within ± 2 sd", "NLPD (nats/point)", "warning below"],
                  [(chk.n, f"{chk.coverage:.0%}", chk.nlpd, f"{chk.threshold:.0%}")])
    if chk.warning:
        html += f"<p><strong>Warning:</strong> {_html.escape(chk.warning)}.</p>"
    return f"{name}: model check", html
