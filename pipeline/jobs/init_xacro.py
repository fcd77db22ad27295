"""``dcmap init --urdf robot.urdf.xacro --frame NAME``: a config for a xacro description.

The file is expanded with ``xacrodoc`` (from the package registry: it needs no ROS installation,
where the ``xacro`` package alone fails on ``$(find …)``), with ``--xacro-arg name:=value`` for its
``<xacro:arg>`` values and ``--package-path NAME=DIR`` to resolve ``$(find NAME)`` and
``package://NAME/…`` (packages are also found by walking up from the file to a ``package.xml``).
A package that cannot be resolved is one line naming it and the option. The expanded URDF is
written beside the config (``<config stem>.from-xacro.urdf``, which the map reads and the fingerprint
covers; ``[robot] xacro`` names the original), then the config by the URDF path.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

from pipeline.errors import InputError, RobotSpecError
from pipeline.jobs.init_urdf import Derived, InitOptions, InitResult, stage_derived_urdf, write_urdf_starter
from pipeline.model.urdf_tree import MAX_URDF_BYTES, resolve_file


def is_xacro(value: str) -> bool:
    """A ``--urdf`` value naming a xacro file (``.xacro``, ``.urdf.xacro``)."""
    return value.endswith(".xacro")


def _pairs(items: tuple[str, ...], sep: str, option: str, form: str) -> dict[str, str]:
    out = {}
    for item in items:
        name, ok, value = item.partition(sep)
        if not ok or not name or not value:
            raise InputError(f"expected {form}, got {item!r}", option)
        out[name] = value
    return out


def expand(path: Path, args: tuple[str, ...], package_paths: tuple[str, ...]) -> str:
    """The URDF text of xacro file ``path`` (module docstring); one error line on failure."""
    from xacrodoc import XacroDoc, packages

    subargs = _pairs(args, ":=", "--xacro-arg", "NAME:=VALUE")
    pkgs = {k: str(Path(v).resolve()) for k, v in _pairs(package_paths, "=", "--package-path", "NAME=DIR").items()}
    if path.stat().st_size > MAX_URDF_BYTES:
        raise RobotSpecError(f"larger than the {MAX_URDF_BYTES / 1e6:.1f} MB accepted", str(path), "--urdf")
    packages.reset()
    packages.update_package_cache(pkgs)
    try:
        doc = XacroDoc.from_file(str(path), subargs=subargs)
        return doc.to_urdf_string()
    except Exception as exc:  # xacro wraps PackageNotFoundError in its XacroException; NameError, KeyError, ...
        missing = re.search(r"Package not found: ([A-Za-z0-9_.-]+)", str(exc))
        if missing:
            pkg = missing.group(1)
            raise RobotSpecError(
                f"cannot resolve the package {pkg!r} ($(find {pkg}) or package://{pkg}); give --package-path {pkg}=DIR",
                str(path),
                "--package-path",
            ) from None
        first = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise RobotSpecError(
            f"cannot expand the xacro file ({type(exc).__name__}: {first})", str(path), "--urdf"
        ) from None


def write_xacro_starter(opts: InitOptions, args: tuple[str, ...], package_paths: tuple[str, ...]) -> InitResult:
    """Expand, write ``<to stem>.urdf`` and the config (module docstring); the URDF is removed
    again if the config cannot be written (and had not been there before)."""
    path = resolve_file(opts.urdf, "--urdf")
    text = expand(path, args, package_paths)
    stem = path.name.split(".")[0]
    to = Path(opts.to) if opts.to else Path(f"{stem}.toml")
    tmp, urdf = stage_derived_urdf(to, "xacro", text, opts.force)
    try:
        return write_urdf_starter(
            replace(opts, urdf=str(tmp.resolve()), to=to), Derived("xacro", str(path), staged=(tmp, urdf))
        )
    finally:
        tmp.unlink(missing_ok=True)
