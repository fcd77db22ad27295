"""A selection's result (chosen actuators, α per point before and after, history) and its
reports: JSON with units, the seed 001 Table 3 comparison."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.jsonio import number as _num
from pipeline.jsonio import plain
from pipeline.model.actuators import ActuatorSet
from pipeline.model.levels import POINT_FIELDS, PerformancePoint
from pipeline.selection.problem import UNITS


@dataclass(repr=False)
class SelectionResult:
    """A selection: status ``ok`` | ``infeasible`` | ``not_converged``, and everything to report."""

    method: str
    mode: str
    status: str
    message: str
    actuators: ActuatorSet
    start: ActuatorSet  # the heuristic's gravity-based start (Υ_min of the optimisation)
    alpha_before: np.ndarray  # (k,) with the robot's own actuators
    alpha_after: np.ndarray  # (k,)
    points: tuple[PerformancePoint, ...]
    history: list = field(default_factory=list)
    cost: float = float("nan")
    info: dict = field(default_factory=dict)

    @property
    def peak_torque(self) -> np.ndarray:
        return self.actuators.peak_torque

    def __repr__(self) -> str:
        """One line: method, mode, status, the chosen motors and the smallest α after; not the
        history (``history``, ``to_dict()`` hold everything)."""
        names = ", ".join(a.name for a in self.actuators.actuators)
        low = float(np.min(self.alpha_after)) if len(self.alpha_after) else float("nan")
        return (
            f"SelectionResult(method={self.method!r}, mode={self.mode!r}, status={self.status!r}, "
            f"actuators=[{names}], min_alpha_after={low:.4g}, steps={len(self.history)})"
        )

    def to_dict(self) -> dict:
        """JSON-ready, units in ``units``."""

        def acts(s: ActuatorSet) -> list[dict[str, Any]]:
            return [
                dict(
                    name=a.name,
                    peak_torque=a.peak_torque,
                    max_speed=a.max_speed,
                    rotor_inertia=a.rotor_inertia,
                    mass=a.mass,
                )
                for a in s.actuators
            ]

        return {
            "method": self.method,
            "mode": self.mode,
            "status": self.status,
            "message": self.message,
            "local_optimum_only": self.method == "optimize",
            "cost": _num(self.cost),
            "actuators": acts(self.actuators),
            "start": acts(self.start),
            "points": [
                dict(
                    name=p.name,
                    **dict(zip(POINT_FIELDS, map(float, p.values))),
                    conservative_mixed_velocity_bound=p.mixed_velocity,
                )
                for p in self.points
            ],
            "alpha_before": [_num(x) for x in self.alpha_before],
            "alpha_after": [_num(x) for x in self.alpha_after],
            "history": plain(self.history),
            "info": plain(self.info),
            "units": UNITS,
        }


def comparison_rows(
    original: ActuatorSet, heur: SelectionResult | None, opt: SelectionResult | None
) -> list[tuple[int, float, float | None, float | None]]:
    """(joint, original, heuristic, optimised) peak torques [N·m], seed 001 Table 3 layout."""
    rows = []
    for i in range(original.n):
        rows.append(
            (
                i + 1,
                original.peak_torque[i],
                heur.peak_torque[i] if heur is not None else None,
                opt.peak_torque[i] if opt is not None else None,
            )
        )
    return rows


def comparison_markdown(
    original: ActuatorSet,
    heur: SelectionResult | None,
    opt: SelectionResult | None,
    seed: dict | None = None,
    units: Sequence[str] = (),
) -> str:
    """Markdown table of peak torques per joint (N·m; N for the motor of a prismatic joint);
    ``seed`` adds columns (name -> values). ``units``: (n,) each motor's torque unit
    (:attr:`pipeline.model.robot.Robot.motor_units`); when they differ a ``Unit`` column says which."""
    unit_col = bool(units) and len(set(units)) > 1
    cols = ["Joint", *(["Unit"] if unit_col else []), "Original"]
    cols += (["Heuristic"] if heur else []) + (["Optimisation"] if opt else [])
    seed = seed or {}
    cols += list(seed)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for i, (j, o, h, p) in enumerate(comparison_rows(original, heur, opt)):
        vals = [str(j), *([units[i]] if unit_col else []), f"{o:.4g}"]
        vals += ([f"{h:.4g}"] if heur else []) + ([f"{p:.3g}"] if opt else [])
        vals += [f"{v[i]:g}" for v in seed.values()]
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines)
