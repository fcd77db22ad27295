"""Commands: actuator selection (select), seed 001 §3.

``python -m pipeline select ROBOT --method heuristic|optimize --catalog FILE [--points ...] [--q ...]
[--workspace] [--mode average|all] [--out DIR]``. Writes ``<out>/<method>_<single|workspace_MODE>.json``
(chosen actuators, α per point before/after, iteration history, units) and prints a seed-001
Table-3-like comparison. Exit 0 when every point is satisfied; 1 when the catalogue cannot satisfy
them (outputs are still written, the reason in one line); 2 on malformed input.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from pipeline import api
from pipeline.cli.app import app, quiet, quiet_option
from pipeline.cli.options import TARGET_HELP, target
from pipeline.errors import SelectionError

if TYPE_CHECKING:
    from pipeline.api import PerformancePoint, Selection


@app.command("select")
def select_cmd(
    robot: str = typer.Argument(..., metavar="TARGET", help=TARGET_HELP),
    method: str = typer.Option(
        "heuristic",
        "--method",
        help="heuristic (seed 001 §3.1, discrete) | optimize (§3.2, interpolated, local optimum)",
    ),
    catalog: Path | None = typer.Option(
        None, "--catalog", help="actuator catalogue CSV (default: the robot's catalogue)"
    ),
    points: str | None = typer.Option(
        None,
        "--points",
        help=(
            "'vd,wd,F,M,v,w[,payload];...' (m/s^2, rad/s^2, N, N*m, m/s, rad/s, kg); default: [[points]] of the config"
        ),
    ),
    q: str | None = typer.Option(
        None, "--q", help="joint angles 'q1,...,qn' in rad (default: selection.q of the config)"
    ),
    workspace: bool = typer.Option(
        False,
        "--workspace",
        help="require the points over the config's grid (seed 001 §3.4) instead of one configuration",
    ),
    mode: str | None = typer.Option(
        None,
        "--mode",
        help=(
            "workspace mode: average (eq. 18, weights from the config's selection table) | all (every "
            "configuration); default: selection.mode of the config"
        ),
    ),
    out: str | None = typer.Option(
        None,
        "--out",
        metavar="DIR|URL",
        help="output directory or object-store URL (s3://, gs://, abfs://) (default: outputs/<robot>/selection)",
    ),
    config: Path | None = typer.Option(None, "--config", help="run config TOML (default: configs/<ROBOT>.toml)"),
    scheduler: str = typer.Option(
        "processes",
        help="workspace mode: where configurations are evaluated: processes | threads | sync | tcp://HOST:PORT",
    ),
    workers: int | None = typer.Option(None, help="local Dask workers for --workspace (default: CPU count)"),
    include_colliding: bool = typer.Option(
        False, "--include-colliding", help="--workspace: keep the grid's configurations in proven collision"
    ),
    quiet_: bool = quiet_option(),
) -> None:
    """Choose actuators that satisfy performance points (Bowling & Khatib, seed 001 §3)."""
    import numpy as np

    quiet(quiet_)
    t = target(robot) if config is None else None
    cfg = t.load_config() if t is not None else api.load_config(robot, str(config))
    pts = api.parse_points_text(points) if points is not None else None
    qv = np.array(api.parse_numbers(q, "--q", cfg.robot.n)) if q is not None else None
    _warn_mixed(pts if pts is not None else cfg.points)
    sel = api.run_selection(
        cfg,
        method=method,
        catalog=catalog,
        points=pts,
        q=qv,
        workspace=workspace,
        mode=mode,
        scheduler=scheduler,
        workers=workers,
        include_colliding=include_colliding,
    )
    here = t.out if t is not None else api.default_out(robot)
    files = api.write_selection(sel, cfg, out=out if out else here / "selection")
    _print_report(sel, files)
    res = sel.result
    if res.status == "infeasible":
        raise SelectionError(f"selection infeasible: {res.message}")


def _warn_mixed(points: Iterable[PerformancePoint]) -> None:
    for p in points:
        if p.mixed_velocity:
            typer.echo(
                f"warning: point {p.name} has both |v| and |w| nonzero: the Coriolis term uses the conservative "
                "mixed bound (beyond seed 001), so the capability at this point may be understated. No action needed "
                "unless you need seed 001's equations: then give |v| or |w| alone",
                err=True,
            )


def _print_report(sel: Selection, files: list) -> None:
    """The report of ``dcmap select``: the seed 001 Table 3 comparison, α per point, cost, status
    and the files written."""
    rob, method, heur, res = sel.problem.robot, sel.method, sel.heuristic, sel.result
    opt = method == "optimize"
    typer.echo(f"{rob.name}: {method}, {sel.where}, catalogue {sel.catalog.path}")
    units = [u for u, _ in rob.motor_units]
    typer.echo(api.comparison_markdown(rob.actuators, heur, res if opt else None, units=units))
    typer.echo("")
    typer.echo("| point | alpha original | alpha heuristic" + (" | alpha optimised |" if opt else " |"))
    typer.echo("|---|---|---|" + ("---|" if opt else ""))
    for i, p in enumerate(sel.problem.points):
        cells = [
            p.name + (" (mixed bound)" if p.mixed_velocity else ""),
            f"{res.alpha_before[i]:.4g}",
            f"{heur.alpha_after[i]:.4g}",
        ]
        if opt:
            cells.append(f"{res.alpha_after[i]:.4g}")
        typer.echo("| " + " | ".join(cells) + " |")
    if opt:
        typer.echo(
            f"cost (eq. 14): optimised {res.cost:.6g}, heuristic "
            f"{res.info.get('heuristic_cost', float('nan')):.6g}; local optimum only"
        )
    typer.echo(f"status: {res.status}: {res.message}")
    for f in files:
        typer.echo(f"wrote {f}")
