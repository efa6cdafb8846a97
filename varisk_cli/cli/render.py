"""`varisk render RUN --trial N`: a filmstrip PNG (and GIF) of a stored uBot-5 rollout, replayed in MuJoCo."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from varisk_cli.cli.common import console, guarded, print_json
from varisk_cli.errors import UserError


@guarded
def command(
    run: Annotated[Path, typer.Argument(help="Run folder of a MuJoCo task (ubot_impact, ubot_variable_risk).")],
    trial: Annotated[int, typer.Option("--trial", help="Trial number (see `varisk show RUN`).")],
    out: Annotated[Path | None, typer.Option("--out", help="PNG to write (default: RUN/render/trial_NNNNNN.png).")] = None,
    frames: Annotated[int, typer.Option("--frames", min=1, max=40, help="Frames in the strip.")] = 8,
    duration: Annotated[float, typer.Option("--duration", min=0.1, max=10.0,
                                            help="Seconds after the impact the strip covers (it starts 0.1 s before).")] = 1.5,
    gif: Annotated[bool, typer.Option("--gif", help="Also write an animated GIF (25 frames/s) next to the PNG.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Replay trial N from its stored θ and seed and draw it frame by frame (like thesis Fig. 4.7).

    Needs an offscreen OpenGL: MUJOCO_GL=egl (default; `apt-get install -y libegl1`) or
    MUJOCO_GL=osmesa (`apt-get install -y libosmesa6`).
    """
    gl = os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        from varisk_cli.report.render import render_trial
    except RuntimeError as err:  # mujoco refuses to import with an unknown MUJOCO_GL
        raise UserError("MUJOCO_GL", str(err), "set MUJOCO_GL=egl (or osmesa for software rendering)", gl) from None

    if out is not None:
        from varisk_cli.store.run import check_output_path

        check_output_path(out, "--out")
    result = render_trial(run, trial, out=out, frames=frames, duration=duration, gif=gif)
    if as_json:
        print_json(result)
        return
    c = console()
    # the filmstrip's own words (a brace: "braced, no damage"; an impact: "recovered" / "failed at …")
    state = result.get("outcome") or ("diverged" if result["diverged"] else "failed" if result["failed"] else "recovered")
    if "reached" in result:  # a lift (ubot_lift) has no impact
        state = "diverged" if result["diverged"] else "fell" if result["failed"] else (
            f"goal at {result['end_time']:.2f} s" if result["reached"] else "no goal by T")
        c.print(f"trial {trial}: {state}, replayed cost {result['replayed_cost']:.6g} (stored {result['stored_cost']:.6g})")
    else:
        c.print(f"trial {trial}: {state}, momentum {result['momentum']:.2f} Ns, replayed cost "
                f"{result['replayed_cost']:.6g} (stored {result['stored_cost']:.6g})")
    if not result["matches"]:
        c.print("[bold yellow]warning:[/] the replay does not reproduce the stored cost: the simulator or its "
                "parameters changed since the run" + ("" if result["mjcf_matches"] else " (the MJCF hash differs)"))
    c.print(f"filmstrip: {result['png']}")
    if "gif" in result:
        c.print(f"animation: {result['gif']}")
