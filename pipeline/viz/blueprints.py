"""The default layouts (Rerun blueprints) of the map recording and of the selection recording."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import rerun.blueprint as rrb


def blueprint(sets: list[str], root: str, has_stats: bool, payload: tuple[str, ...] = ()) -> rrb.Blueprint:
    import rerun.blueprint as rrb

    s0 = sets[0]
    world = rrb.SpatialInformation(target_frame=root, show_axes=True)
    arm = rrb.Tabs(
        rrb.Spatial3DView(
            name="Arm, worst-case directions, workspace (alpha %)",
            origin="/",
            contents=["+ robot/**", f"+ workspace/{s0}/alpha_pct"],
            spatial_information=world,
        ),
        rrb.Spatial3DView(
            name="Arm, workspace (|v'|_b m/s^2)",
            origin="/",
            contents=["+ robot/**", f"+ workspace/{s0}/acc_lin_b"],
            spatial_information=world,
        ),
        *[
            rrb.Spatial3DView(
                name=f"Arm, workspace ({c} m_max kg)",
                origin="/",
                contents=["+ robot/**", f"+ workspace/{s0}/{c}"],
                spatial_information=world,
            )
            for c in payload
        ],
        *[
            rrb.Spatial3DView(
                name=f"workspace {s}", origin="/", contents=[f"+ workspace/{s}/**"], spatial_information=world
            )
            for s in sets[1:]
        ],
    )
    series = rrb.Vertical(
        rrb.TimeSeriesView(name="alpha [%]", origin="timeseries/alpha_pct"),
        rrb.TimeSeriesView(name="|v'|_b [m/s^2]", origin="timeseries/acc_lin_b"),
        rrb.TimeSeriesView(name="|w'|_b [rad/s^2]", origin="timeseries/acc_ang_b"),
    )
    right: list[rrb.Container | rrb.View] = [
        rrb.Spatial2DView(name="DCC at rest, current configuration (x: |v'|/ref, y: -|w'|/ref)", origin="dcc"),
        series,
    ]
    if has_stats:
        right.append(rrb.Spatial3DView(name="Statistical hypersurfaces", origin="hypersurface"))
    return rrb.Blueprint(
        rrb.Horizontal(arm, *right, column_shares=[4, 2, 2, 2][: 1 + len(right)]),
        rrb.TimePanel(state="expanded"),
        collapse_panels=False,
    )


def selection_blueprint() -> rrb.Blueprint:
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Spatial3DView(
            name="Capability surfaces: original / heuristic / optimised (x: |v'|/ref, y: |w'|/ref, z: |v|/ref)",
            origin="selection",
        ),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )
