"""``robots``: the built-in robots, one line each (the command line's formatting of :mod:`pipeline.api`)."""

from __future__ import annotations

from pipeline import api


def robots_lines() -> list[str]:
    """One line per built-in robot: name, joints, task rows, grid, actuator sets, description."""
    lines = []
    for name in api.robot_names():
        cfg = api.load_config(name)
        rob = cfg.robot
        table = cfg.written("robot") or {}
        desc, task = table.get("description", ""), ",".join(table.get("task", []))
        sets = ", ".join(s.name for s in cfg.actuator_sets)
        line = (
            f"{name:<8} {rob.n} joints, task {task or '?'}; grid {cfg.grid.kind}, {cfg.grid.size} configurations; "
            f"actuator sets: {sets}"
        )
        lines.append(line + (f"; {desc}" if desc else ""))
    return lines
