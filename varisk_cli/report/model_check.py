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
    html += table(["held-out points", "within ± 2 sd", "NLPD (nats/point)", "warning below", "mean share"],
                  [(chk.n, f"{chk.coverage:.0%}", chk.nlpd, f"{chk.threshold:.0%}", f"{chk.mean_share:.2f}")])
    html += ("<p>Mean share: how much of the costs' spread the fitted mean carries (sd of the predictive mean "
             "over the data / sd of the costs); the rest the model calls noise.</p>")
    for w in (chk.warning, chk.mean_warning):
        if w:
            html += f"<p><strong>Warning:</strong> {_html.escape(w)}.</p>"
    return f"{name}: model check", html
