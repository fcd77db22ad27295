"""Commands: actuator selection (select), seed 001 §3.

``python -m pipeline select ROBOT --method heuristic|optimize --catalog FILE [--points ...] [--q ...]
[--workspace] [--mode average|all] [--out DIR]``. Writes ``<out>/<method>_<single|workspace_MODE>.json``
(chosen actuators, α per point before/after, iteration history, units) and prints a seed-001
Table-3-like comparison. Exit 0 when every point is satisfied; 1 when the catalogue cannot satisfy
them (outputs are still written, the reason in one line); 2 on malformed input.
"""

from __future__ import annotations

from pathlib import Path

import typer

from pipeline.cli.app import app, quiet, quiet_option
from pipeline.datasets import derived
from pipeline.errors import SelectionError
from pipeline.model.config import parse_numbers


@app.command("select")
def select_cmd(
    robot: str = typer.Argument(
        ..., metavar="ROBOT", help="built-in robot (configs/<ROBOT>.toml) or a path to a .toml"
    ),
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
        help=(
            "workspace mode: where configurations are evaluated: processes | threads | sync | tcp://HOST:PORT (as "
            "for map)"
        ),
    ),
    workers: int | None = typer.Option(None, help="local Dask workers for --workspace (default: CPU count)"),
    quiet_: bool = quiet_option(),
):
    """Choose actuators that satisfy performance points (Bowling & Khatib, seed 001 §3)."""
    import numpy as np

    from pipeline import faults
    from pipeline.datasets.storage import default_out, out_location
    from pipeline.jobs.selection import run_selection
    from pipeline.model.config import load_config
    from pipeline.selection import comparison_markdown, parse_points_text

    quiet(quiet_)
    cfg = load_config(robot, str(config) if config else None)
    rob = cfg.robot
    pts = parse_points_text(points) if points is not None else None
    qv = np.array(parse_numbers(q, "--q", rob.n)) if q is not None else None
    for p in pts if pts is not None else cfg.points:
        if p.mixed_velocity:
            typer.echo(
                f"warning: point {p.name} has both |v| and |w| nonzero: the Coriolis term uses the conservative "
                "mixed bound (beyond seed 001)",
                err=True,
            )
    sel = run_selection(
        cfg,
        method=method,
        catalog=catalog,
        points=pts,
        q=qv,
        workspace=workspace,
        mode=mode,
        scheduler=scheduler,
        workers=workers,
    )
    problem, heur, res, where, cat = sel.problem, sel.heuristic, sel.result, sel.where, sel.catalog
    pts = problem.points
    outdir = out_location(out) if out else default_out(robot) / "selection"
    path = outdir / f"{method}_{sel.tag}.json"
    doc = sel.to_dict()
    doc["provenance"] = derived.provenance(
        {"fingerprint": cfg.fingerprint()},
        {
            "method": method,
            "mode": problem.mode,
            "catalog": str(cat.path),
            "points": [p.values.tolist() for p in pts],
            "q": problem.q.tolist() if problem.mode == "single" else None,
            "selection": cfg.raw.get("selection"),
        },
        "select",
    )
    from pipeline.viz.recording import record_selection

    derived.drop_output_manifest(path)  # the report is the selection's manifest: written last
    rrd = record_selection(
        outdir / f"{method}_{sel.tag}.rrd",
        problem,
        heur,
        res if method == "optimize" else None,
        stats=cfg.raw.get("stats"),
        source=str(cfg.path),
    )
    faults.point("select.before-report")
    derived.write_selection_report(path, doc, [rrd.path])

    typer.echo(f"{rob.name}: {method}, {where}, catalogue {cat.path}")
    typer.echo(comparison_markdown(rob.actuators, heur, res if method == "optimize" else None))
    typer.echo("")
    hdr = "| point | alpha original | alpha heuristic" + (" | alpha optimised |" if method == "optimize" else " |")
    typer.echo(hdr)
    typer.echo("|---|---|---|" + ("---|" if method == "optimize" else ""))
    for i, p in enumerate(pts):
        cells = [
            p.name + (" (mixed bound)" if p.mixed_velocity else ""),
            f"{res.alpha_before[i]:.4g}",
            f"{heur.alpha_after[i]:.4g}",
        ]
        if method == "optimize":
            cells.append(f"{res.alpha_after[i]:.4g}")
        typer.echo("| " + " | ".join(cells) + " |")
    if method == "optimize":
        typer.echo(
            f"cost (eq. 14): optimised {res.cost:.6g}, heuristic "
            f"{res.info.get('heuristic_cost', float('nan')):.6g}; local optimum only"
        )
    typer.echo(f"status: {res.status}: {res.message}")
    typer.echo(f"wrote {path}")
    typer.echo(f"wrote {rrd.path}")
    if res.status == "infeasible":
        raise SelectionError(f"selection infeasible: {res.message}")
