"""``TARGET``: what every command that reads a run or a robot takes, resolved in one stated order.

A TARGET is a built-in robot (``puma560``), a run's name under ``outputs/`` (``myarm``), a config
file (``arm.toml``), an output directory (``outputs/puma560``, ``/data/run1``) or a URL
(``file:///data/run1``, ``s3://bucket/run1``). :func:`resolve_target` reads it in this order:

1. a URL (the location parser, :func:`pipeline.datasets.storage.out_location`, sees a scheme): the
   output there; its config from its manifest;
2. an explicit path (it holds a ``/``, starts with ``.`` or ``~``, or ends in ``.toml``): a
   directory is an output directory (config from its manifest), a file is a config file (its run
   is ``outputs/<its [robot] name>``);
3. a bare name: the run ``outputs/NAME`` when it exists (a ``manifest.json``), with the config its
   manifest names; otherwise the built-in config ``configs/NAME.toml`` (its run, if mapped, is
   ``outputs/NAME``). When both exist and the run was made from another config file than the
   built-in one, :attr:`Target.note` says which was used (the run);
4. else, a bare name that is an existing directory here is that output directory (the older form);
   anything else is one :class:`~pipeline.errors.InputError` naming TARGET and the forms it takes.

``--out DIR|URL`` means the same on every command that reads a run: the run's output location,
which overrides where TARGET's run would be (the config still comes from that run's manifest
when it has one, else from TARGET).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.datasets.storage import OUTPUTS, Location, default_out, out_location, storage_errors
from pipeline.errors import InputError
from pipeline.model.robot import CONFIGS, SIMPLE_NAME

if TYPE_CHECKING:
    from pipeline.datasets.manifest import Manifest
    from pipeline.model.config import RunConfig

#: The help text of TARGET, for every command that takes one.
TARGET_HELP = (
    "a built-in robot (see `robots`), a run's name under outputs/, a config file (.toml), an output directory "
    "or a URL (file://, s3://, gs://, abfs://)"
)
#: What TARGET was taken for (:attr:`Target.kind`).
KINDS = ("url", "directory", "config", "run", "robot")


@dataclass(frozen=True)
class Target:
    """A resolved TARGET: ``kind`` (one of :data:`KINDS`), ``out`` (the run's output location; it
    may hold no run yet: a robot or a config not mapped), ``robot`` and ``config`` (what
    :func:`pipeline.model.config.load_config` takes: a built-in name or a path, and an optional
    config file), and ``note`` (one line when a bare name was both a run and a built-in config
    that differ, else None)."""

    given: str
    kind: str
    out: Location
    robot: str
    config: str | None = None
    note: str | None = None

    def load_config(self) -> RunConfig:
        """The run config of this target (a run's: the config file its manifest names)."""
        from pipeline.errors import OutputError
        from pipeline.model.config import load_config

        if not self.robot and not self.config:
            raise OutputError(f"no map run here (no manifest.json), so no config; {_FORMS}", str(self.out), "TARGET")
        return load_config(self.robot, self.config)


@storage_errors  # a store that cannot be reached: one line about ``out``
def _manifest(out: Location) -> Manifest | None:
    """The manifest at ``out``; None when there is none or it cannot be read (the command that
    reads the run reports why, as it did before TARGET was resolved here)."""
    from pipeline.datasets.manifest import Manifest
    from pipeline.errors import OutputError

    try:
        return Manifest.load(out) if out.is_dir() else None
    except OutputError:
        return None


def _of_run(given: str, kind: str, out: Location, fallback: str | None = None) -> Target:
    """A target whose config comes from the manifest at ``out`` (else ``fallback``, a robot name
    or a config path; None: the run must have a manifest)."""
    man = _manifest(out)
    if man is not None and (man.robot or man.config):
        return Target(given, kind, out, man.robot or given, man.config or None)
    return Target(given, kind, out, fallback or "", None)  # no run (yet): the command reading it says so


_FORMS = f"TARGET is {TARGET_HELP}"


def _explicit_path(text: str) -> bool:
    return "/" in text or "\\" in text or text.startswith((".", "~")) or text.endswith(".toml")


def _bare_name(name: str) -> Target:
    run, builtin = OUTPUTS / name, CONFIGS / f"{name}.toml"
    man = _manifest(run) if run.is_dir() else None
    if man is not None:
        t = _of_run(name, "run", run, name)
        used = Path(t.config).resolve() if t.config else builtin.resolve()
        if builtin.is_file() and used != builtin.resolve():
            note = f"{name}: the run {run} (its config {t.config}), not the built-in {builtin}"
            t = replace(t, note=note)
        return t
    if builtin.is_file():
        return Target(name, "robot", run, name)
    if Path(name).is_dir():  # an output directory here, named without a path (the older form)
        return _of_run(name, "directory", Path(name))
    raise InputError(f"unknown robot or run {name!r}: not a built-in robot and no run {run}; {_FORMS}", name, "TARGET")


def resolve_target(target: str | Path | Location, out: str | Location | None = None) -> Target:
    """TARGET resolved in the order of the module docstring; ``out`` (``--out``) overrides the
    run's location. Raises a one-line :class:`~pipeline.errors.InputError` for a TARGET of none
    of the forms."""
    if out is None:
        return _resolve(target)
    where = out_location(out)
    man = _manifest(where)
    try:
        t = _resolve(target)
    except InputError:  # ROBOT --out DIR: the older form, where ROBOT only names the run
        t = Target(str(target), "robot", where, str(target))
    if man is not None and (man.robot or man.config):
        return Target(t.given, t.kind, where, man.robot or t.robot, man.config or t.config)
    return replace(t, out=where, note=None)


def _resolve(target: str | Path | Location) -> Target:
    """:func:`resolve_target` without ``--out``."""
    text = str(target)
    loc = out_location(target, "TARGET")  # a URL: its scheme checked by the location parser
    if not isinstance(loc, Path) or text.lower().startswith("file://"):
        t = _of_run(text, "url", loc)
    elif _explicit_path(text) or isinstance(target, Path):
        path = Path(text).expanduser()
        if path.is_dir():
            t = _of_run(text, "directory", path)
        elif path.suffix == ".toml" or path.is_file():
            t = Target(text, "config", default_out(str(path)) if path.is_file() else OUTPUTS / path.stem, str(path))
        else:
            raise InputError(f"no such file or directory; {_FORMS}", text, "TARGET")
    elif SIMPLE_NAME.fullmatch(text):
        t = _bare_name(text)
    else:
        raise InputError(f"expected a robot, run, config file, output directory or URL; {_FORMS}", text, "TARGET")
    return t
