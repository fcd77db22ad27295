"""Derived outputs of a map run, and the rules that keep them from mixing with another run.

A map run writes ``capability/``, ``dcc/`` and ``manifest.json``. Everything else in its output
directory is *derived* from it:

============  =======================================  ====================================
kind          path (in ``OUT``)                         rebuilt by
============  =======================================  ====================================
stats         ``stats/part-<set>.parquet``              ``python -m pipeline stats ROBOT``
figures       ``figures/*.png|svg``                     ``python -m pipeline plot ROBOT``
recording     ``<robot>.rrd``                           ``python -m pipeline record ROBOT``
selection     ``selection/<method>_<mode>.json|.rrd``   ``python -m pipeline select ROBOT ...``
compare       ``compare/part-<A>--<B>.parquet``, …      ``python -m pipeline compare OUT ...``
report        ``report.html``                           ``python -m pipeline report OUT``
============  =======================================  ====================================

Rules:

- Every derived output records the **fingerprint of the map** it was built from
  (:func:`map_fingerprint`) and a **hash of its own settings** (``[stats]``, ``[selection]``, the
  recording options; :func:`settings_hash`). ``stats/`` keeps both in its Parquet schema metadata
  (``dcmap.fingerprint``, ``dcmap.settings_hash``), and so does ``compare/``; figures, the
  report and recordings in a provenance file
  next to them (``figures/provenance.json``, ``<file>.rrd.provenance.json``,
  ``report.html.provenance.json``); selection reports in
  their JSON (``provenance``).
- ``map --overwrite`` removes every derived output (:func:`remove_derived`).
- ``record``, ``plot`` and ``show`` refuse an input whose map fingerprint is not the map's
  (:func:`require_fresh`): exit 2, one line naming the stale output and the command that
  rebuilds it. ``stats`` rebuilds its own output. ``verify`` checks them all (:func:`problems`).
- A map that is not complete (interrupted, killed, or still running) is refused by ``query``,
  ``stats``, ``record`` and ``plot`` unless ``--allow-partial`` is given (:func:`require_complete`).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Sequence

from pipeline.datasets.storage import Location, open_input, out_location, part_names, remove_tree
from pipeline.errors import OutputError


def _loc(out):
    """A local path or an object-store location (:func:`pipeline.datasets.storage.out_location`)."""
    return out_location(out) if isinstance(out, str) else out


CMD = "python -m pipeline"
PROVENANCE = "provenance.json"
#: The run report (``python -m pipeline report OUT``), in OUT.
REPORT = "report.html"


def map_fingerprint(manifest: dict) -> str:
    """The fingerprint a derived output must carry: the map's, from its manifest. (Its scope,
    what the map uses, is defined by :meth:`pipeline.model.config.RunConfig.fingerprint`.)"""
    return str(manifest.get("fingerprint") or "")


def settings_hash(settings) -> str:
    """sha256 (16 hex digits) of a JSON-able settings object, keys sorted: the identity of a
    derived output's own settings."""
    text = json.dumps(settings, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def provenance(manifest: dict, settings, command: str) -> dict:
    """The provenance record of a derived output built from the map of ``manifest``."""
    return {
        "map_fingerprint": map_fingerprint(manifest),
        "settings_hash": settings_hash(settings),
        "settings": settings,
        "command": command,
        "built": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def provenance_path(output: Location) -> Location:
    """Where the provenance of ``output`` lives: ``figures/provenance.json`` for a folder,
    ``<file>.provenance.json`` for a file."""
    output = _loc(output)
    return output / PROVENANCE if output.suffix == "" else output.with_name(output.name + "." + PROVENANCE)


def write_provenance(output: Location, prov: dict) -> None:
    from pipeline.datasets.storage import write_json_atomic

    p = provenance_path(output)
    p.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(prov, p)


def read_provenance(output: Location) -> dict | None:
    """The provenance of a figures folder, a recording or a stats folder; None when it records none."""
    output = _loc(output)
    if output.name in ("stats", "compare") and output.is_dir():
        import pyarrow.parquet as pq

        parts: list[Location] = sorted(output.glob("part-*.parquet"))
        if not parts:
            return None
        try:
            with open_input(parts[0]) as src:
                meta = pq.read_schema(src).metadata or {}
        except Exception:
            return None
        fp = meta.get(b"dcmap.fingerprint")
        sh = meta.get(b"dcmap.settings_hash") or b""
        return {"map_fingerprint": fp.decode() if fp else "", "settings_hash": sh.decode()}
    p = provenance_path(output)
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def rebuild_command(kind: str, robot: str, out: Location) -> str:
    if kind in ("compare", "report"):
        return f"{CMD} {kind} {out}" + (" --sets A,B" if kind == "compare" else "")
    sub = {"stats": "stats", "figures": "plot", "recording": "record", "selection": "select"}[kind]
    return f"{CMD} {sub} {robot} --out {out}" + (" --method ..." if kind == "selection" else "")


def _kind(output: Location) -> str:
    output = _loc(output)
    if output.suffix == ".rrd":
        return "selection" if output.parent.name == "selection" else "recording"
    if output.suffix == ".json":
        return "selection"
    if output.suffix == ".html":
        return "report"
    return {"stats": "stats", "figures": "figures", "compare": "compare"}.get(output.name, "figures")


def stale_reason(output: Location, manifest: dict) -> str | None:
    """Why ``output`` (a stats or figures folder, a recording) does not belong to the map of
    ``manifest``; None when it does (or does not exist)."""
    output = _loc(output)
    if not output.exists():
        return None
    prov = read_provenance(output)
    if prov is None or not prov.get("map_fingerprint"):
        return "records no map fingerprint (built by an older version)"
    got, want = prov["map_fingerprint"], map_fingerprint(manifest)
    if got != want:
        return f"built from another map run (fingerprint {got[:12]}, the map's is {want[:12]})"
    return None


def require_fresh(out: Location, manifest: dict, outputs: Sequence[Location]) -> None:
    """Refuse (OutputError, exit 2) the first of ``outputs`` that is stale, naming it and the
    command that rebuilds it."""
    out = _loc(out)
    for o in outputs:
        why = stale_reason(o, manifest)
        if why:
            cmd = rebuild_command(_kind(o), str(manifest.get("robot", "ROBOT")), out)
            raise OutputError(f"stale: {why}; rebuild it with `{cmd}`", str(o))


def recordings(out: Location) -> list[Location]:
    return sorted(_loc(out).glob("*.rrd"))


def remove_derived(out: Location) -> list[Location]:
    """Remove every derived output of ``out`` (``map --overwrite``). Returns what was removed."""
    out = _loc(out)
    gone: list[Location] = []
    for d in ("stats", "figures", "selection", "compare"):
        if (out / d).exists():
            remove_tree(out / d)
            gone.append(out / d)
    reports = [r for r in (out / REPORT, out / f"{REPORT}.{PROVENANCE}") if r.exists()]
    for f in [*out.glob("*.rrd"), *out.glob("*.rrd." + PROVENANCE), *out.glob(".*.rrd.tmp*"), *reports]:
        f.unlink(missing_ok=True)
        gone.append(f)
    return gone


def problems(out: Location, manifest: dict, stats_settings_hash: str | None = None) -> list[str]:
    """Problems of the derived outputs of ``out`` (for ``verify``): stale or unstamped outputs,
    and a ``stats/`` built with other ``[stats]`` settings than ``stats_settings_hash``."""
    out = _loc(out)
    robot = str(manifest.get("robot", "ROBOT"))
    found = [p for p in (out / "stats", out / "figures", out / "compare") if p.is_dir()] + recordings(out)
    found += [out / REPORT] if (out / REPORT).exists() else []
    msgs = []
    for o in found:
        why = stale_reason(o, manifest)
        if why:
            msgs.append(f"{o}: stale derived output: {why}; rebuild it with `{rebuild_command(_kind(o), robot, out)}`")
    st = out / "stats"
    if st.is_dir() and stats_settings_hash and not any(m.startswith(f"{st}:") for m in msgs):
        prov = read_provenance(st) or {}
        if prov.get("settings_hash") and prov["settings_hash"] != stats_settings_hash:
            msgs.append(
                f"{st}: built with [stats] settings other than the config's; "
                f"rebuild it with `{rebuild_command('stats', robot, out)}`"
            )
    msgs += _other_run_problems(out)
    reports: list[Location] = sorted((out / "selection").glob("*.json")) if (out / "selection").is_dir() else []
    for j in reports:
        try:
            doc = json.loads(j.read_text())
        except (OSError, ValueError):
            msgs.append(f"{j}: unreadable selection report")
            continue
        fp = (doc.get("provenance") or {}).get("map_fingerprint")
        if fp != map_fingerprint(manifest):
            why = "records no map fingerprint" if not fp else "built for another map config (fingerprint differs)"
            cmd = rebuild_command("selection", robot, out)
            msgs.append(f"{j}: stale derived output: {why}; rebuild it with `{cmd}`")
    return msgs


def _other_run_problems(out: Location) -> list[str]:
    """A ``compare/`` part of two runs whose second run (``dcmap.other_run``) now holds another
    map than the one it was compared with (``dcmap.other_fingerprint``)."""
    import pyarrow.parquet as pq

    from pipeline.datasets.storage import read_manifest

    msgs = []
    parts: list[Location] = sorted((out / "compare").glob("part-*.parquet")) if (out / "compare").is_dir() else []
    for p in parts:
        try:
            with open_input(p) as src:
                meta = pq.read_schema(src).metadata or {}
        except Exception:
            continue
        other, fp = meta.get(b"dcmap.other_run"), meta.get(b"dcmap.other_fingerprint")
        if other is None or fp is None:
            continue
        loc = _loc(other.decode())
        man = read_manifest(loc) if loc.is_dir() else None
        if man is None or map_fingerprint(man) != fp.decode():
            why = "is gone" if man is None else "holds another map run now"
            msgs.append(
                f"{p}: stale derived output: the compared run {loc} {why}; "
                f"rebuild it with `{CMD} compare {out} {loc} --sets A,B`"
            )
    return msgs


# ---------------------------------------------------------------------------------------------
# Partial runs


def completeness(out: Location, manifest: dict) -> tuple[int, int | None]:
    """(complete capability parts on disk, planned parts or None when the manifest does not say)."""
    done = len(part_names(_loc(out) / "capability"))
    total = manifest.get("parts")
    return done, int(total) if isinstance(total, int) else None


def partial_line(out: Location, manifest: dict) -> str:
    """``the map run is 'interrupted': 7 of 40 parts complete (17 %)``."""
    done, total = completeness(out, manifest)
    status = manifest.get("status")
    frac = f"{done} of {total} parts complete ({100 * done / total:.0f} %)" if total else f"{done} parts on disk"
    return f"the map run is {status!r}, not complete: {frac}"


def require_complete(out: Location, allow_partial: bool = False) -> tuple[dict, str | None]:
    """The manifest of the map in ``out`` and, for an incomplete run allowed by
    ``allow_partial``, the warning to print. An incomplete run without ``allow_partial`` is an
    OutputError (exit 2) saying how complete it is and both ways out."""
    from pipeline.datasets.storage import read_manifest

    out = _loc(out)
    man = read_manifest(out) if out.is_dir() else None
    if man is None:
        raise OutputError(
            f"no map output here (manifest.json missing); run `{CMD} map ROBOT --out DIR` first", str(out)
        )
    if man.get("status") == "complete":
        return man, None
    line = partial_line(out, man)
    if not allow_partial:
        raise OutputError(
            f"{line}; run the same `map` command again to finish it, or pass --allow-partial", str(out), "manifest.json"
        )
    return man, f"warning: {out}: {line}; using the parts on disk (--allow-partial)"
