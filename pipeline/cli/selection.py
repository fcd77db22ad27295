"""Commands: actuator selection (select), seed 001 §3.

``python -m pipeline select ROBOT --method heuristic|optimize --catalog FILE [--points ...] [--q ...]
[--workspace] [--mode average|all] [--out DIR]``. Writes ``<out>/<method>_<single|workspace_MODE>.json``
(chosen actuators, α per point before/after, iteration history, units) and prints a seed-001
Table-3-like comparison. Exit 0 when every point is satisfied; 1 when the catalogue cannot satisfy
them (outputs are still written, the reason in one line); 2 on malformed input.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Optional

import typer

from pipeline.errors import CatalogError, InputError, SelectionError
from pipeline.datasets.storage import OUTPUTS
from pipeline.cli.app import app, parse_floats, quiet, quiet_option
from pipeline.datasets import derived


@app.command("select")
def select_cmd(
    robot: str = typer.Argument(..., metavar="ROBOT", help="built-in robot (configs/<ROBOT>.toml) or a path to a .toml"),
    method: str = typer.Option("heuristic", "--method", help="heuristic (seed 001 §3.1, discrete) | optimize (§3.2, interpolated, local optimum)"),
    catalog: Optional[Path] = typer.Option(None, "--catalog", help="actuator catalogue CSV (default: the robot's catalogue)"),
    points: Optional[str] = typer.Option(None, "--points", help="'vd,wd,F,M,v,w;...' (m/s^2, rad/s^2, N, N*m, m/s, rad/s); default: the [[points]] of the config"),
    q: Optional[str] = typer.Option(None, "--q", help="joint angles 'q1,...,qn' in rad (default: selection.q of the config)"),
    workspace: bool = typer.Option(False, "--workspace", help="require the points over the config's grid (seed 001 §3.4) instead of one configuration"),
    mode: Optional[str] = typer.Option(None, "--mode", help="workspace mode: average (eq. 18, weights from the config's selection table) | all (every configuration); default: selection.mode of the config"),
    out: Optional[Path] = typer.Option(None, "--out", help="output directory (default: outputs/<robot>/selection)"),
    config: Optional[Path] = typer.Option(None, "--config", help="run config TOML (default: configs/<ROBOT>.toml)"),
    scheduler: str = typer.Option("processes", help="workspace mode: where configurations are evaluated: processes | threads | sync | tcp://HOST:PORT (as for map)"),
    workers: Optional[int] = typer.Option(None, help="local Dask workers for --workspace (default: CPU count)"),
    quiet_: bool = quiet_option(),
):
    """Choose actuators that satisfy performance points (Bowling & Khatib, seed 001 §3)."""
    import numpy as np

    from pipeline.model.actuators import load_catalog
    from pipeline.model.config import load_config
    from pipeline.selection import Problem, comparison_markdown, heuristic, optimize, parse_points_text, parse_selection_table

    quiet(quiet_)
    stack = contextlib.ExitStack()
    if method not in ("heuristic", "optimize"):
        raise InputError(f"expected heuristic or optimize, got {method!r}", "--method")
    if mode is not None and mode not in ("average", "all"):
        raise InputError(f"expected average or all, got {mode!r}", "--mode")
    if mode is not None and not workspace:
        raise InputError("--mode applies only with --workspace", "--mode")
    cfg = load_config(robot, str(config) if config else None)
    rob = cfg.robot
    settings = parse_selection_table(cfg.raw.get("selection"), rob.n, cfg.grid.size, str(cfg.path))
    pts = parse_points_text(points) if points is not None else cfg.points
    if not pts:
        raise InputError("no performance points: give --points or [[points]] in the config", "--points")
    if catalog is not None:
        cat = load_catalog(catalog)
    elif method == "optimize" and settings.optimize_catalog is not None:
        cat = load_catalog(settings.optimize_catalog)
    elif rob.catalog is not None:
        cat = rob.catalog
    else:
        raise InputError("no catalogue: give --catalog (the robot spec names none)", "--catalog")
    if method == "optimize":
        try:
            cat.check_monotonic()
        except CatalogError as exc:
            raise CatalogError(f"{exc.message}; --method optimize needs a monotonic catalogue: pass --catalog FILE or set "
                               f"[selection] optimize_catalog in {cfg.path} (e.g. catalogs/seed001_table2_new_monotone.csv)",
                               exc.source, exc.key) from None
    if workspace:
        if q is not None:
            raise InputError("--q and --workspace exclude each other (the workspace is the config's grid)", "--q")
        Q = cfg.grid.chunk(0, cfg.grid.size)
        md = mode or settings.mode
        client = None
        if scheduler != "sync":
            from pipeline.jobs.mapping import dask_client

            nw = workers or os.cpu_count() or 1
            client = stack.enter_context(dask_client(scheduler, nw))
            nw = max(1, len(client.scheduler_info().get("workers", {})))
        chunk = max(1, -(-len(Q) // nw)) if client is not None else len(Q)
        from pipeline.jobs import progress

        passes = progress.Passes("select")
        stack.callback(passes.close)
        problem = Problem(rob, Q, pts, md, settings.weights if md == "average" else None, client=client, chunk=chunk,
                          progress=passes)
        where = f"workspace ({len(Q)} configurations of the grid, mode {md}, evaluated on the {scheduler} scheduler)"
    else:
        if q is not None:
            qv = np.array(parse_floats(q, rob.n, "--q"))
        elif settings.q is not None:
            qv = settings.q
        else:
            raise InputError("no configuration: give --q (rad) or [selection] q in the config", "--q")
        problem = Problem(rob, qv[None], pts, "single")
        where = "q = [" + ", ".join(f"{v:.4g}" for v in qv) + "] rad"
    for name in problem.mixed_points:
        typer.echo(f"warning: point {name} has both |v| and |w| nonzero: the Coriolis term uses the conservative mixed bound (beyond seed 001)", err=True)

    with stack:
        heur = heuristic(problem, cat)
        res = heur if method == "heuristic" else optimize(problem, cat, heur)

    outdir = Path(out) if out else OUTPUTS / rob.name / "selection"
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        tag = "single" if problem.mode == "single" else f"workspace_{problem.mode}"
        path = outdir / f"{method}_{tag}.json"
        doc = res.to_dict()
        doc.update(robot=rob.name, configurations=problem.q.tolist(), where=where,
                   weights=problem.weights.tolist(), original=[a.name for a in rob.actuators.actuators],
                   heuristic=heur.to_dict() if method == "optimize" else None)
        doc["provenance"] = derived.provenance(
            {"fingerprint": cfg.fingerprint()},
            {"method": method, "mode": problem.mode, "catalog": str(cat.path), "points": [p.values.tolist() for p in pts],
             "q": problem.q.tolist() if problem.mode == "single" else None, "selection": cfg.raw.get("selection")}, "select")
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(doc, indent=2))
        os.replace(tmp, path)
    except OSError as exc:
        from pipeline.errors import OutputError

        raise OutputError(f"cannot write ({exc})", str(outdir)) from None
    from pipeline.viz.recording import record_selection

    rrd = record_selection(outdir / f"{method}_{tag}.rrd", problem, heur, res if method == "optimize" else None,
                           stats=cfg.raw.get("stats"), source=str(cfg.path))

    typer.echo(f"{rob.name}: {method}, {where}, catalogue {cat.path}")
    typer.echo(comparison_markdown(rob.actuators, heur, res if method == "optimize" else None))
    typer.echo("")
    hdr = "| point | alpha original | alpha heuristic" + (" | alpha optimised |" if method == "optimize" else " |")
    typer.echo(hdr)
    typer.echo("|---|---|---|" + ("---|" if method == "optimize" else ""))
    for i, p in enumerate(pts):
        cells = [p.name + (" (mixed bound)" if p.mixed_velocity else ""), f"{res.alpha_before[i]:.4g}", f"{heur.alpha_after[i]:.4g}"]
        if method == "optimize":
            cells.append(f"{res.alpha_after[i]:.4g}")
        typer.echo("| " + " | ".join(cells) + " |")
    if method == "optimize":
        typer.echo(f"cost (eq. 14): optimised {res.cost:.6g}, heuristic {res.info.get('heuristic_cost', float('nan')):.6g}; local optimum only")
    typer.echo(f"status: {res.status}: {res.message}")
    typer.echo(f"wrote {path}")
    typer.echo(f"wrote {rrd.path}")
    if res.status == "infeasible":
        raise SelectionError(f"selection infeasible: {res.message}")
