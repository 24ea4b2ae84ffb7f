"""The blueprint shipped with the logger: the 3-D site, the four behaviour plots, the
supervisor's instructions and interventions, and the latency per hop."""

import rerun.blueprint as rrb

BEHAVIOURS = ["inner_distance", "height", "speed", "safety_distance"]


def blueprint() -> rrb.Blueprint:
    """3-D view on the left; behaviour plots (preference Ĥ, truth h*, measured R on one plot
    per behaviour) in the middle; instructions, interventions, collisions and latency right."""
    plots = [
        rrb.TimeSeriesView(origin=f"behaviour/{b}", name=b.replace("_", " "))
        for b in BEHAVIOURS
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="site"),
            rrb.Vertical(*plots),
            rrb.Vertical(
                rrb.TextLogView(origin="supervisor", name="instructions and interventions"),
                rrb.TimeSeriesView(origin="supervisor/intervening", name="intervening"),
                rrb.TimeSeriesView(origin="events/collisions", name="collision events"),
                rrb.TimeSeriesView(origin="latency", name="latency per hop (ms)"),
            ),
            column_shares=[3, 2, 2],
        ),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )
