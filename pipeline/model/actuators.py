"""Actuators, actuator sets and catalogues.

An actuator is the motor that drives one rotor of the transmission (seed 001 §3): peak torque
Υ_bound [N·m] (motor side), maximum rotor speed [rad/s], rotor inertia [kg·m²] and, optionally,
mass [kg] and continuous (rated, thermal) torque [N·m] (motor side; None: not given, then no
thermal check, see :mod:`pipeline.dce.trajectory`). Its speed–torque model (``speed_torque``) is
``"linear"`` (the default: the torque capacity falls linearly from Υ_bound at rest to 0 at the
no-load speed θ̇_max, a motor's datasheet curve) or ``"flat"`` (full torque up to θ̇_max: what a
URDF's ``<limit velocity>``, a speed *limit*, says). An :class:`ActuatorSet` is one actuator per
motor, in motor order.

Values must lie in a physical range (:data:`RANGES`): peak torque in (0, 1e6] N·m, speed in
(0, 1e5] rad/s, rotor inertia in [0, 1e2] kg·m², mass in [0, 1e5] kg.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import CatalogError, ConfigError
from pipeline.model.fields import table

#: Catalogue columns: header spelling (with unit) -> field name. ``mass[kg]`` and
#: ``continuous_torque[N*m]`` are optional (an empty ``continuous_torque`` cell: not given).
COLUMNS = {
    "name": "name",
    "peak_torque[N*m]": "peak_torque",
    "max_speed[rad/s]": "max_speed",
    "rotor_inertia[kg*m^2]": "rotor_inertia",
    "mass[kg]": "mass",
    "continuous_torque[N*m]": "continuous_torque",
    "speed_torque": "speed_torque",
}
REQUIRED = ("name", "peak_torque[N*m]", "max_speed[rad/s]", "rotor_inertia[kg*m^2]")
#: Speed–torque models (module docstring).
SPEED_TORQUE = ("linear", "flat")
#: Physical range of each numeric field: (lower, lower bound included, upper), SI units.
RANGES = {
    "peak_torque": (0.0, False, 1e6),  # N·m
    "max_speed": (0.0, False, 1e5),  # rad/s
    "rotor_inertia": (0.0, True, 1e2),  # kg·m²
    "mass": (0.0, True, 1e5),  # kg
}
UNITS = {"peak_torque": "N*m", "max_speed": "rad/s", "rotor_inertia": "kg*m^2", "mass": "kg"}


@dataclass(frozen=True)
class Actuator:
    """One motor. Units: N·m (motor side), rad/s (rotor), kg·m², kg; ``continuous_torque`` [N·m]
    (motor side, the rated torque it can give without overheating), None when not given."""

    name: str
    peak_torque: float
    max_speed: float
    rotor_inertia: float
    mass: float = 0.0
    continuous_torque: float | None = None
    speed_torque: str = "linear"

    def check(self, source: str, key: str) -> None:
        """Raise :class:`CatalogError` unless every value is finite and in its :data:`RANGES`."""
        for fname, (lo, closed, hi) in RANGES.items():
            v = getattr(self, fname)
            ok = isinstance(v, (int, float)) and math.isfinite(v) and (v >= lo if closed else v > lo) and v <= hi
            if not ok:
                interval = f"{'[' if closed else '('}{lo:g}, {hi:g}]"
                raise CatalogError(
                    f"{fname} must be a finite number in {interval} {UNITS[fname]}, got {v!r}", source, f"{key}.{fname}"
                )
        if self.speed_torque not in SPEED_TORQUE:
            raise CatalogError(
                f"speed_torque must be one of {', '.join(SPEED_TORQUE)}, got {self.speed_torque!r}",
                source,
                f"{key}.speed_torque",
            )
        c = self.continuous_torque
        if c is not None and not (isinstance(c, (int, float)) and math.isfinite(c) and c > 0):
            raise CatalogError(
                f"continuous_torque must be a finite number > 0 (or empty: not given), got {c!r}",
                source,
                f"{key}.continuous_torque",
            )


@dataclass(frozen=True)
class ActuatorSet:
    """One actuator per motor. Arrays have shape (n,)."""

    name: str
    actuators: tuple[Actuator, ...]

    @property
    def n(self) -> int:
        return len(self.actuators)

    def _arr(self, f: str) -> np.ndarray:
        return np.array([getattr(a, f) for a in self.actuators], dtype=float)

    @property
    def peak_torque(self) -> np.ndarray:
        """Υ_bound, (n,) N·m."""
        return self._arr("peak_torque")

    @property
    def max_speed(self) -> np.ndarray:
        """(n,) rad/s."""
        return self._arr("max_speed")

    @property
    def rotor_inertia(self) -> np.ndarray:
        """(n,) kg·m²."""
        return self._arr("rotor_inertia")

    @property
    def mass(self) -> np.ndarray:
        """(n,) kg."""
        return self._arr("mass")

    @property
    def continuous_torque(self) -> np.ndarray:
        """(n,) N·m, motor side; NaN where not given."""
        return np.array([math.nan if a.continuous_torque is None else a.continuous_torque for a in self.actuators])

    @property
    def flat_speed_torque(self) -> np.ndarray:
        """(n,) bool: actuators with the flat speed–torque model (no torque lost below θ̇_max)."""
        return np.array([a.speed_torque == "flat" for a in self.actuators], dtype=bool)

    @property
    def names(self) -> list[str]:
        return [a.name for a in self.actuators]

    def with_peak_torque(self, peak: np.ndarray, name: str | None = None) -> ActuatorSet:
        """The same set with new peak torques (N·m), e.g. for a redesign."""
        acts = tuple(replace(a, peak_torque=float(p)) for a, p in zip(self.actuators, peak))
        return ActuatorSet(name or self.name, acts)


@dataclass(frozen=True)
class Catalog:
    """A list of actuators read from a CSV file, sorted by peak torque (ascending)."""

    path: str
    entries: tuple[Actuator, ...]
    has_mass: bool = False
    _by_name: dict = field(default_factory=dict, compare=False, repr=False)

    def __getitem__(self, name: str) -> Actuator:
        try:
            return self._by_name[name]
        except KeyError:
            raise CatalogError(f"no actuator named {name!r} (known: {', '.join(self._by_name)})", self.path) from None

    @property
    def peak_torque(self) -> np.ndarray:
        return np.array([a.peak_torque for a in self.entries])

    def index(self, name: str) -> int:
        return [a.name for a in self.entries].index(self[name].name)

    def check_monotonic(self) -> None:
        """Interpolation (seed 001 §3.2) needs peak torques strictly increasing and rotor inertia
        and mass non-decreasing with peak torque; raise :class:`CatalogError` naming the first
        offending pair of rows otherwise (the seed drops the PUMA motors for this reason)."""
        e = self.entries
        for lo, hi in zip(e, e[1:]):
            if not hi.peak_torque > lo.peak_torque:
                raise CatalogError(
                    f"peak torques must be strictly increasing for interpolation: {lo.name!r} and {hi.name!r} share "
                    f"{lo.peak_torque} N*m",
                    self.path,
                    "peak_torque[N*m]",
                )
            for f, col in (("rotor_inertia", "rotor_inertia[kg*m^2]"), ("mass", "mass[kg]")):
                if getattr(hi, f) < getattr(lo, f):
                    raise CatalogError(
                        f"not monotonic for interpolation: {f} falls from {getattr(lo, f)} ({lo.name!r}) to "
                        f"{getattr(hi, f)} ({hi.name!r}) as peak torque rises; drop or correct one of them",
                        self.path,
                        col,
                    )


def _csv_rows(p: Path, src: str) -> list[list[str]]:
    """The rows of the catalogue CSV ``p``, or a CatalogError (not found, unreadable, empty)."""
    if not p.is_file():
        raise CatalogError("catalogue file not found", src)
    try:
        with p.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise CatalogError(f"cannot read as CSV ({exc})", src) from None
    if not rows:
        raise CatalogError("empty file; expected a header " + ",".join(REQUIRED), src)
    return rows


def _catalog_header(row: list[str], src: str) -> list[str]:
    """The header's column names: each one of :data:`COLUMNS`, every :data:`REQUIRED` one, no duplicate."""
    header = [h.strip() for h in row]
    unknown = [col for col in header if col not in COLUMNS]
    if unknown:
        raise CatalogError(
            f"unknown column {unknown[0]!r}; expected columns {', '.join(COLUMNS)} (units in brackets)", src, unknown[0]
        )
    missing = [col for col in REQUIRED if col not in header]
    if missing:
        raise CatalogError(f"missing column {missing[0]!r}", src, missing[0])
    if len(set(header)) != len(header):
        raise CatalogError("duplicate column", src)
    return header


def _catalog_values(rec: dict[str, str], src: str, where: str) -> dict:
    """The :class:`Actuator` fields of one catalogue row (numbers in SI; ``speed_torque`` default linear)."""
    vals: dict = {}
    if "speed_torque" in rec:
        vals["speed_torque"] = rec["speed_torque"] or "linear"
    for col, f in COLUMNS.items():
        if col in ("name", "speed_torque") or col not in rec:
            continue
        if f == "continuous_torque" and not rec[col]:
            continue  # optional cell: not given
        try:
            vals[f] = float(rec[col])
        except ValueError:
            raise CatalogError(f"{col} must be a number, got {rec[col]!r}", src, where) from None
    return vals


def load_catalog(path: str | Path) -> Catalog:
    """Read and validate an actuator catalogue CSV (units in the header, see catalogs/README.md)."""
    p = Path(path)
    src = str(p)
    rows = _csv_rows(p, src)
    header = _catalog_header(rows[0], src)
    entries: list[Actuator] = []
    seen: set[str] = set()
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        where = f"line {lineno}"
        if len(row) != len(header):
            raise CatalogError(f"expected {len(header)} fields, got {len(row)}", src, where)
        rec = dict(zip(header, (c.strip() for c in row)))
        name = rec["name"]
        if not name or name in seen:
            raise CatalogError(f"duplicate actuator name {name!r}" if name else "empty name", src, where)
        seen.add(name)
        act = Actuator(name=name, **_catalog_values(rec, src, where))
        act.check(src, where)
        entries.append(act)
    if not entries:
        raise CatalogError("no actuators in catalogue", src)
    entries.sort(key=lambda a: (a.peak_torque, a.name))
    return Catalog(src, tuple(entries), "mass[kg]" in header, {a.name: a for a in entries})


def actuator_from_spec(item: Any, catalog: Catalog | None, source: str, key: str) -> Actuator:
    """An actuator from a spec entry: a catalogue name, or an inline table with the fields of
    :class:`Actuator` (``peak_torque`` N·m, ``max_speed`` rad/s, ``rotor_inertia`` kg·m², ``mass`` kg,
    ``continuous_torque`` N·m, ``speed_torque`` "linear" or "flat")."""
    if isinstance(item, str):
        if catalog is None:
            raise ConfigError(f"actuator {item!r} names a catalogue entry but no 'catalog' is given", source, key)
        act = catalog[item]
        return act
    if isinstance(item, dict):
        allowed = {"name", "peak_torque", "max_speed", "rotor_inertia", "mass", "continuous_torque", "speed_torque"}
        table(item, key, sorted(allowed), source)
        for f in ("peak_torque", "max_speed", "rotor_inertia"):
            if f not in item:
                raise ConfigError(f"inline actuator needs '{f}'", source, key)
        try:
            act = Actuator(
                name=str(item.get("name", key)),
                peak_torque=_num(item["peak_torque"]),
                max_speed=_num(item["max_speed"]),
                rotor_inertia=_num(item["rotor_inertia"]),
                mass=_num(item.get("mass", 0.0)),
                continuous_torque=_num(item["continuous_torque"]) if "continuous_torque" in item else None,
                speed_torque=str(item.get("speed_torque", "linear")),
            )
        except (TypeError, ValueError):
            raise ConfigError("actuator fields must be numbers", source, key) from None
        act.check(source, key)
        return act
    raise ConfigError(f"expected a catalogue name or an inline table, got {item!r}", source, key)


def _num(v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(v)
    return float(v)
