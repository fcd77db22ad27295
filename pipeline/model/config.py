"""Run configuration: ``configs/<robot>.toml`` = robot spec + grid + actuator sets + levels +
performance points. Units are SI (angles in the grid as its ``unit`` says)::

    [grid]  ...                        # see pipeline.model.grid
    [[actuator_sets]]
    name = "original"                  # no other key: the robot's own actuators
    [[actuator_sets]]
    name = "redesign"
    scale_peak_torque = [1, 1, 0.5, 1, 1, 1]   # and/or actuators = [...] (catalogue names/inline)
    [[levels]]                         # DCCs at these speeds/forces (besides rest)
    vel_lin = 0.5                      # m/s   (also vel_ang rad/s, force N, moment N*m)
    [[points]]                         # performance points (seed 001 eq. 5)
    name = "p1"
    acc_lin = 9.8                      # m/s^2 (also acc_ang rad/s^2, force N, moment N*m,
                                       #        vel_lin m/s, vel_ang rad/s)
    [run]
    chunk = 20000                      # configurations per task
    velocity = true                    # false: no velocity terms (as map --no-velocity)
    [payload_capacity]                 # optional: payload capacity maps (pipeline.dce.payload)
    com = [0.0, 0.0, 0.0]              # m, payload centre of mass in the operational frame
    radius_of_gyration = 0.0           # m (inertia m*rho^2*I), or inertia_per_kg = [ixx, iyy,
                                       #   izz, ixy, ixz, iyz] in m^2 (kg*m^2 per kg)
    bound = 20.0                       # kg, largest payload searched
    tolerance = 0.001                  # kg
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import COMPUTE_VERSION, SCHEMA_VERSION
from pipeline.errors import ConfigError, InputError
from pipeline.jsonio import plain
from pipeline.model.actuators import ActuatorSet, actuator_from_spec
from pipeline.model.code import code_hash
from pipeline.model.collision_geometry import (
    CollisionModel,
    collision_key,
    collision_notes,
    collision_of,
)
from pipeline.model.fields import integer, is_number, table
from pipeline.model.grid import Grid, grid_from_table
from pipeline.model.levels import POINT_FIELDS, Level, PayloadCapacity, PayloadGeometry, PerformancePoint
from pipeline.model.mimic import no_ik
from pipeline.model.place import PlaceSpace, place_from_table
from pipeline.model.robot import Robot, read_toml, robot_from_table, spec_path
from pipeline.model.scene import Scene, scene_from_tables
from pipeline.model.selection_config import SelectionSettings, parse_selection_table
from pipeline.model.stats_config import StatsConfig, parse_stats_table
from pipeline.model.taskgrid import task_grid_from_table

DEFAULT_CHUNK = 20000
#: Stated range of ``[run] chunk`` and ``--chunk`` (rows per task; a worker holds one chunk at a time).
MAX_CHUNK = 10**7


@dataclass(frozen=True)
class RunConfig:
    """Everything a map run needs, validated."""

    path: Path
    robot: Robot
    grid: Grid
    actuator_sets: tuple[ActuatorSet, ...]
    levels: tuple[Level, ...]
    points: tuple[PerformancePoint, ...]
    chunk: int
    #: the canonical JSON text (sorted keys) of each table as written in the file, for the
    #: fingerprint, the resume diff and the provenance of derived outputs (:meth:`written`); the
    #: values the code uses are the parsed fields
    written_tables: tuple[tuple[str, str], ...] = ()
    payload_capacity: PayloadCapacity | None = None
    stats: StatsConfig = field(default_factory=StatsConfig)
    selection: SelectionSettings = field(default_factory=SelectionSettings)
    #: ``[retime] acc_limit``: joint acceleration limits (n,) [rad/s², m/s² for a prismatic joint] of
    #: ``dcmap retime``, or None (no acceleration limits)
    acc_limit: tuple[float, ...] | None = None
    #: ``[place]``: the base poses ``dcmap place`` searches (:mod:`pipeline.model.place`), or None
    place: PlaceSpace | None = None
    warnings: tuple[str, ...] = ()  # one line each, for stderr and the manifest
    notes: tuple[str, ...] = ()  # facts worth keeping with a run (the manifest), not warnings
    scene: Scene = Scene()  # [scene] and the base pose (pipeline.model.scene)
    #: ``[run] velocity``: False maps without the velocity terms (as ``map --no-velocity``)
    velocity: bool = True
    #: not an init field: ``dataclasses.replace`` (an edit in memory) starts with a fresh memo
    _memo: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    def actuator_set(self, name: str) -> ActuatorSet:
        for s in self.actuator_sets:
            if s.name == name:
                return s
        raise ConfigError(
            f"unknown actuator set {name!r}; known: {', '.join(s.name for s in self.actuator_sets)}",
            str(self.path),
            "actuator_sets",
        )

    def written(self, table: str) -> Any:
        """The table ``table`` as written in the file (a fresh copy of its JSON form: TOML dates
        as strings), or None when the file has no such table."""
        text = dict(self.written_tables).get(table)
        return None if text is None else json.loads(text)

    def fingerprint_parts(self) -> dict[str, str]:
        """What the map's fingerprint covers, one sha256 (or value) per item, so that a refusal can
        say *what* differs: the schema and compute versions, the compute code as a token stream
        (:func:`~pipeline.model.code.code_hash`), each config table the map uses (:data:`MAP_KEYS`),
        the URDF (or the MJCF it is read from), the catalogue, a grid file, and the chunk size.
        Editing ``[stats]`` or ``[selection]``, the CLI or the viz code does not change it."""
        if "parts" in self._memo:
            return self._memo["parts"]

        def sha(b: bytes) -> str:
            return hashlib.sha256(b).hexdigest()

        parts = {
            "schema_version": str(SCHEMA_VERSION),
            "compute_version": str(COMPUTE_VERSION),
            "code": code_hash(),
            "chunk": str(self.chunk),
        }
        written = dict(self.written_tables)
        for key in MAP_KEYS:
            if key in written:
                parts[f"config.{key}"] = sha(written[key].encode())
        parts["parsed"] = sha(json.dumps(plain(self.map_inputs()), sort_keys=True).encode())
        parts[self.robot.description.kind] = self.robot.description.sha256  # the URDF's or the MJCF's bytes
        if self.robot.catalog is not None:
            parts["catalog"] = sha(Path(self.robot.catalog.path).read_bytes())
        if self.grid.kind in ("file", "task") and self.grid.path:
            parts["grid_file"] = sha(Path(self.grid.path).read_bytes())
        parts["collision"] = collision_key(self.collision())
        self._memo["parts"] = parts
        return parts

    def map_inputs(self) -> dict:
        """The parsed values the map uses (grid, actuator sets, levels, points, payload capacity,
        the robot's task rows, transmission and frame, chunk): a config edited in memory
        (``dataclasses.replace``) changes its fingerprint as an edited file does."""
        r = self.robot
        return {
            "grid": asdict(self.grid),
            "actuator_sets": [asdict(s) for s in self.actuator_sets],
            "levels": [asdict(lv) for lv in self.levels],
            "points": [asdict(p) for p in self.points],
            "payload_capacity": None if self.payload_capacity is None else asdict(self.payload_capacity),
            "robot": {
                "task_rows": r.task_rows,
                "transmission": r.transmission,
                "frame": r.frame_name,
                "redundancy": r.redundancy,
                "locked_joints": r.locked_joints,
                "actuators": asdict(r.actuators),
            },
            "chunk": self.chunk,
        }

    def collision(self) -> CollisionModel | None:
        """The collision geometry of the robot in its scene (None: the URDF has none), loaded on
        first use (meshes read and hulled here, on the client), once."""
        if "collision" not in self._memo:
            self._memo["collision"] = collision_of(self.robot, self.scene)
        return self._memo["collision"]

    def collision_notes(self) -> tuple[str, ...]:
        """The manifest's notes on the collision check (pairs, mesh mode, margin; or that
        collisions are not checked): :func:`pipeline.model.collision_geometry.collision_notes`."""
        return collision_notes(self.collision())

    def fingerprint(self) -> str:
        """sha256 over :meth:`fingerprint_parts`: a resumed run must match it exactly. Computed
        once per loaded config (every map task stamps it on its parts)."""
        if "fingerprint" not in self._memo:
            text = json.dumps(self.fingerprint_parts(), sort_keys=True)
            self._memo["fingerprint"] = hashlib.sha256(text.encode()).hexdigest()
        return self._memo["fingerprint"]


#: Config tables that the map uses (the fingerprint covers these, not [stats] or [selection]).
MAP_KEYS = ("robot", "grid", "actuator_sets", "levels", "points", "run", "payload_capacity", "scene")


def _float(v: object, src: str, key: str, minimum: float | None = 0.0) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"expected a finite number, got {v!r}", src, key)
    if minimum is not None and v < minimum:
        raise ConfigError(f"expected a number >= {minimum}, got {v!r}", src, key)
    return float(v)


#: The keys of an ``[[actuator_sets]]`` entry.
SET_KEYS = ("name", "actuators", "scale_peak_torque", "description")


def _set_name(t: Any, key: str, seen: set[str], src: str) -> str:
    """The name of the actuator set table ``t``: letters, digits, ``_``, ``-``, ``.``, unique."""
    if not isinstance(t, dict) or not isinstance(t.get("name"), str) or not t["name"]:
        raise ConfigError("each actuator set needs a name", src, key)
    table(t, key, SET_KEYS, src)
    name = t["name"]
    if not all(ch.isalnum() or ch in "_-." for ch in name):
        raise ConfigError(
            f"actuator set name {name!r} may hold only letters, digits, '_', '-', '.' (it names files)",
            src,
            f"{key}.name",
        )
    if name in seen:
        raise ConfigError(f"duplicate actuator set name {name!r}", src, key)
    return name


def _scaled(s: ActuatorSet, k: Any, n: int, src: str, key: str) -> ActuatorSet:
    """``s`` with its peak torques times the positive factors ``k`` (one per motor), still in the
    physical range of each actuator."""
    if not isinstance(k, list) or len(k) != n:
        raise ConfigError(f"expected {n} positive factors", src, key)
    f = np.array([_float(x, src, key, None) for x in k])
    if np.any(f <= 0):
        raise ConfigError("factors must be > 0", src, key)
    s = s.with_peak_torque(s.peak_torque * f)
    for j, a in enumerate(s.actuators):  # the scaled torques stay in the physical range
        a.check(src, f"{key}[{j}]")
    return s


def _one_set(t: dict, robot: Robot, src: str, key: str) -> ActuatorSet:
    """One ``[[actuator_sets]]`` entry: the robot's actuators, or ``actuators`` (catalogue names or
    inline tables), optionally with ``scale_peak_torque``."""
    acts = robot.actuators.actuators
    if "actuators" in t:
        a = t["actuators"]
        if not isinstance(a, list) or len(a) != robot.n:
            raise ConfigError(f"expected {robot.n} actuators (one per motor)", src, f"{key}.actuators")
        acts = tuple(actuator_from_spec(x, robot.catalog, src, f"{key}.actuators[{j}]") for j, x in enumerate(a))
    s = ActuatorSet(t["name"], tuple(acts))
    if "scale_peak_torque" in t:
        s = _scaled(s, t["scale_peak_torque"], robot.n, src, f"{key}.scale_peak_torque")
    return s


def _sets(items: Any, robot: Robot, src: str) -> tuple[ActuatorSet, ...]:
    if items is None:
        return (ActuatorSet("original", robot.actuators.actuators),)
    if not isinstance(items, list) or not items:
        raise ConfigError("expected a non-empty array of tables [[actuator_sets]]", src, "actuator_sets")
    out: list[ActuatorSet] = []
    seen: set[str] = set()
    for i, t in enumerate(items):
        key = f"actuator_sets[{i}]"
        seen.add(_set_name(t, key, seen, src))
        out.append(_one_set(t, robot, src, key))
    return tuple(out)


#: The keys of a ``[[levels]]`` entry: vel_lin m/s, vel_ang rad/s, force N, moment N*m.
LEVEL_KEYS = ("vel_lin", "vel_ang", "force", "moment")


def _levels(items: Any, src: str) -> tuple[Level, ...]:
    if items is None:
        return ()
    if not isinstance(items, list):
        raise ConfigError("expected an array of tables [[levels]]", src, "levels")
    out = []
    for i, t in enumerate(items):
        key = f"levels[{i}]"
        if not isinstance(t, dict):
            raise ConfigError("expected a table with vel_lin (m/s), vel_ang (rad/s), force (N), moment (N*m)", src, key)
        table(t, key, LEVEL_KEYS, src)
        out.append(Level(**{k: _float(v, src, f"{key}.{k}") for k, v in t.items()}))
    return tuple(out)


def parse_point(t: Any, src: str, key: str) -> PerformancePoint:
    """A performance point from a table with any of ``POINT_FIELDS`` (SI, ≥ 0) and a name."""
    if not isinstance(t, dict):
        raise ConfigError("expected a table", src, key)
    table(t, key, ("name", *POINT_FIELDS, "payload"), src)
    vals = {k: _float(t[k], src, f"{key}.{k}") for k in POINT_FIELDS if k in t}
    if "payload" in t:
        vals["payload"] = _float(t["payload"], src, f"{key}.payload")
    if not any(v for k, v in vals.items() if k != "payload"):
        raise ConfigError("a performance point needs at least one nonzero component", src, key)
    name = t.get("name", key)
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(f"point name must be an identifier (letters, digits, _), got {name!r}", src, f"{key}.name")
    return PerformancePoint(name=name, **vals)


def parse_numbers(
    text: str, source: str, count: int | tuple[int, ...] | None = None, what: str = "", form: str = ""
) -> list[float]:
    """Comma-separated finite numbers (``count`` of them, or one of the counts, when given; spaces and a trailing
    comma are allowed), else a one-line :class:`InputError` naming ``source`` (a file or option),
    ``what`` was parsed and its ``form`` (e.g. the fields and units). The one parser of number
    lists typed on the command line (``--q``, ``--point``, ``--points``)."""
    lead = f"{what}: " if what else ""
    counts = (count,) if isinstance(count, int) else count
    n = f"{counts[0]} " if counts else ""
    form = f" {form}" if form else ""
    try:
        vals = [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise InputError(f"{lead}expected {n}comma-separated numbers{form}, got {text.strip()!r}", source) from None
    if counts and len(vals) not in counts:
        raise InputError(f"{lead}expected {' or '.join(map(str, counts))} numbers{form}, got {len(vals)}", source)
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"{lead}values must be finite", source)
    return vals


def parse_point_text(text: str, source: str, name: str, allow_zero: bool = False) -> PerformancePoint:
    """A performance point from ``"vd,wd,F,M,v,w[,payload]"`` (m/s², rad/s², N, N·m, m/s, rad/s,
    kg): 6 finite magnitudes >= 0 (not all zero unless ``allow_zero``) and an optional payload mass
    >= 0, else a one-line :class:`InputError`."""
    form = "vd,wd,F,M,v,w (m/s^2, rad/s^2, N, N*m, m/s, rad/s) and optionally a payload (kg)"
    vals = parse_numbers(text, source, (6, 7), name, form)
    if any(v < 0 for v in vals):
        raise InputError(f"{name}: components are magnitudes and must be >= 0", source)
    if not allow_zero and not any(vals[:6]):
        raise InputError(f"{name}: a performance point needs at least one nonzero component", source)
    vd, wd, f, mo, v, w = vals[:6]
    payload = vals[6] if len(vals) == 7 else 0.0  # optional, default 0 kg
    return PerformancePoint(vd, wd, f, mo, v, w, payload, name=name)


def _points(items: Any, src: str) -> tuple[PerformancePoint, ...]:
    if items is None:
        return ()
    if not isinstance(items, list):
        raise ConfigError("expected an array of tables [[points]]", src, "points")
    pts = tuple(parse_point(t, src, f"points[{i}]") for i, t in enumerate(items))
    if len({p.name for p in pts}) != len(pts):
        raise ConfigError("point names must be unique", src, "points")
    return pts


#: Every table a config may hold, each parsed when the config is loaded (:func:`load_config`): a
#: new table (``[place]``, ``[scene]``) gets an entry here, a typed field in :class:`RunConfig`
#: and a parser called from :func:`_parse_tables`.
TABLES = (
    "robot",
    "grid",
    "actuator_sets",
    "levels",
    "points",
    "run",
    "selection",
    "stats",
    "payload_capacity",
    "retime",
    "scene",
    "place",  # pipeline.model.place (dcmap place)
)


def _grid(raw: dict, rob: Robot, path: Path) -> Grid:
    """The ``[grid]`` table: joint-space kinds (:mod:`pipeline.model.grid`) or target poses
    (``kind = "task"``, :mod:`pipeline.model.taskgrid`, completed for the robot's task rows)."""
    src = str(path)
    gt = raw.get("grid")
    if not (isinstance(gt, dict) and gt.get("kind") == "task"):
        return grid_from_table(gt, rob.n, rob.lower, rob.upper, src, path.parent)
    from pipeline.model.taskgrid import for_task

    why = no_ik(rob.mimic)
    if why is not None:
        raise ConfigError(why, src, "grid.kind")
    return for_task(task_grid_from_table(gt, rob.n, src, path.parent), gt, rob.task_rows, src)


#: The keys of ``[run]``.
RUN_KEYS = ("chunk", "velocity")


def _chunk(t: Any, src: str) -> int:
    """``[run] chunk``: configurations per task, an integer in [1, :data:`MAX_CHUNK`]."""
    return integer(table(t, "run", RUN_KEYS, src), "chunk", src, "run", default=DEFAULT_CHUNK, low=1, high=MAX_CHUNK)


def _velocity(t: Any, src: str) -> bool:
    """``[run] velocity`` (default true): false maps without the velocity terms, as ``map --no-velocity``
    (an arm with no speed limits, e.g. an MJCF file without ``--max-speed``: ``init --no-velocity``)."""
    v = table(t, "run", RUN_KEYS, src).get("velocity", True)
    if not isinstance(v, bool):
        raise ConfigError(f"expected true or false, got {v!r}", src, "run.velocity")
    return v


def _acc_limit(t: Any, n: int, src: str) -> tuple[float, ...] | None:
    """``[retime] acc_limit``: n positive joint acceleration limits [rad/s², m/s² for a prismatic
    joint], or None (no table)."""
    if t is None:
        return None
    v = table(t, "retime", ("acc_limit",), src).get("acc_limit")
    if not (isinstance(v, list) and len(v) == n and all(is_number(x) and x > 0 for x in v)):
        expected = f"expected {n} positive joint acceleration limits (rad/s^2, m/s^2 for a prismatic joint), got {v!r}"
        raise ConfigError(expected, src, "retime.acc_limit")
    return tuple(float(x) for x in v)


def _parse_tables(raw: dict, path: Path) -> RunConfig:
    """Every table of ``raw`` (the file ``path``, read) parsed into :class:`RunConfig`'s records."""
    src = str(path)
    rob = robot_from_table(raw.get("robot"), path)
    grid = _grid(raw, rob, path)
    sets = _sets(raw.get("actuator_sets"), rob, src)
    return RunConfig(
        path,
        rob,
        grid,
        sets,
        _levels(raw.get("levels"), src),
        _points(raw.get("points"), src),
        _chunk(raw.get("run"), src),
        tuple((k, json.dumps(v, sort_keys=True, default=str)) for k, v in raw.items()),
        _payload_capacity(raw.get("payload_capacity"), src),
        parse_stats_table(raw.get("stats"), src, rob.n_angular > 0),
        parse_selection_table(raw.get("selection"), rob.n, grid.size, src),
        acc_limit=_acc_limit(raw.get("retime"), rob.n, src),
        place=None if raw.get("place") is None else place_from_table(raw["place"], src),
        warnings=rob.warnings + drive_limit_warnings(rob, sets, src),
        notes=rob.notes
        + tuple(
            f"actuator set {s.name!r}: rotor inertia 0 kg*m^2 for every actuator (none given): the mass matrix holds "
            "the link inertia only"
            for s in sets
            if not np.any(s.rotor_inertia)
        ),
        scene=scene_from_tables(raw.get("scene"), raw.get("robot"), src, path.parent),
        velocity=_velocity(raw.get("run"), src),
    )


def load_config(robot: str, config: str | Path | None = None) -> RunConfig:
    """Load the run configuration of a robot (``configs/<robot>.toml``, or ``config``): every
    table (:data:`TABLES`) is parsed and checked now, before anything runs; a bad key or value is
    one :class:`~pipeline.errors.ConfigError` naming the file, the key and what it accepts."""
    path = Path(config) if config else spec_path(robot)
    if config and not path.is_file():
        raise ConfigError("config file not found", str(path))
    return config_from_raw(read_toml(path), path)


def config_from_raw(raw: dict, path: Path) -> RunConfig:
    """The run configuration of the parsed TOML ``raw`` of file ``path``, checked as
    :func:`load_config` checks a file (relative paths resolve against its folder; the file itself
    is not read: ``init`` checks its text before writing it)."""
    for k in raw:
        if k not in TABLES:
            raise ConfigError(f"unknown table; expected {', '.join(sorted(TABLES))}", str(path), k)
    return _parse_tables(raw, path)


def drive_limit_warnings(robot: Robot, sets: tuple[ActuatorSet, ...], src: str) -> tuple[str, ...]:
    """One line per actuator set whose drives exceed the URDF ``<limit>`` of some joint, compared on
    the joint side: the joint torque the drives can give, Σ_k |G_kj| Υ_b,k [N·m], against
    ``effort_j``, and the joint speed the rotors allow alone, min_k θ̇_max,k / |G_kj| [rad/s], against
    ``velocity_j``. Joints whose URDF gives no (or a zero) value are not compared. A warning, not an
    error: the user may know better than the URDF."""
    eff, vel = np.asarray(robot.urdf_effort, dtype=float), np.asarray(robot.urdf_velocity, dtype=float)
    if eff.shape != (robot.n,) or vel.shape != (robot.n,):
        return ()
    G = np.abs(np.asarray(robot.transmission, dtype=float))
    kind = robot.description.kind.upper()  # an MJCF's torque limits (it has no speeds: NaN, not compared)
    out = []
    for s in sets:
        torque = G.T @ s.peak_torque  # (n,) joint side
        with np.errstate(divide="ignore"):
            speed = np.min(np.where(G > 0, s.max_speed[:, None] / G, np.inf), axis=0)
        over = []
        for j, (name, (tu, su)) in enumerate(zip(robot.joint_names, robot.joint_units, strict=True)):
            if eff[j] > 0 and torque[j] > eff[j] * (1 + 1e-9):
                over.append(f"{name} {torque[j]:.4g} {tu} > effort {eff[j]:.4g}")
            if vel[j] > 0 and speed[j] > vel[j] * (1 + 1e-9):
                over.append(f"{name} {speed[j]:.4g} {su} > velocity {vel[j]:.4g}")
        if over:
            out.append(
                f"{src}: actuator set {s.name!r}: drives exceed the {kind} limits (joint side): {'; '.join(over)}. "
                f"The map uses the drives' torque and speed, not the {kind}'s effort and velocity: no action needed if "
                f"the drives are right; otherwise lower them in [[actuator_sets]] (or correct the {kind})"
            )
    return tuple(out)


def _payload_capacity(t: Any, src: str) -> PayloadCapacity | None:
    """Validate ``[payload_capacity]`` (see the module docstring); None when absent."""
    if t is None:
        return None
    key = "payload_capacity"
    table(t, key, ("com", "radius_of_gyration", "inertia_per_kg", "bound", "tolerance"), src)
    if "radius_of_gyration" in t and "inertia_per_kg" in t:
        raise ConfigError("give radius_of_gyration (m) or inertia_per_kg (m^2), not both", src, key)
    com = t.get("com", [0.0, 0.0, 0.0])
    if not isinstance(com, list) or len(com) != 3:
        raise ConfigError(f"expected 3 numbers [x, y, z] (m, operational frame), got {com!r}", src, f"{key}.com")
    cx, cy, cz = (_float(x, src, f"{key}.com", None) for x in com)
    inertia: tuple[float, float, float, float, float, float]
    if "inertia_per_kg" in t:
        v = t["inertia_per_kg"]
        if not isinstance(v, list) or len(v) != 6:
            raise ConfigError(
                "expected 6 numbers [ixx, iyy, izz, ixy, ixz, iyz] (m^2, kg*m^2 per kg)", src, f"{key}.inertia_per_kg"
            )
        ixx, iyy, izz, ixy, ixz, iyz = (_float(x, src, f"{key}.inertia_per_kg", None) for x in v)
        inertia = (ixx, iyy, izz, ixy, ixz, iyz)
    else:
        rho = _float(t.get("radius_of_gyration", 0.0), src, f"{key}.radius_of_gyration")
        inertia = (rho * rho,) * 3 + (0.0,) * 3
    geometry = PayloadGeometry((cx, cy, cz), inertia)
    if np.linalg.eigvalsh(geometry.inertia_matrix).min() < -1e-12:
        raise ConfigError("inertia_per_kg must be positive semi-definite", src, f"{key}.inertia_per_kg")
    bound = _float(t.get("bound", PayloadCapacity.bound), src, f"{key}.bound")
    if bound <= 0:
        raise ConfigError(f"expected a search bound > 0 kg, got {bound!r}", src, f"{key}.bound")
    tol = _float(t.get("tolerance", PayloadCapacity.tolerance), src, f"{key}.tolerance")
    if not 0 < tol < bound:
        raise ConfigError(
            f"expected a tolerance > 0 kg and below the bound ({bound:g} kg), got {tol!r}", src, f"{key}.tolerance"
        )
    return PayloadCapacity(geometry, bound, tol)
