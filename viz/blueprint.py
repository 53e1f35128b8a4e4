"""The default layout: the map (2D), the error plots and the event log side by side."""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from viz import style


def default_blueprint() -> rrb.Blueprint:
    """Map | errors (truth ``e_ρ, e_δρ, e_φ``, clearance; each robot's own ``e_ρ, e_φ``) | log."""
    truth = [rrb.TimeSeriesView(origin=f"/{style.truth_path(k)}", name=f"truth {k}")
             for k in (*style.ERR_KINDS, "clearance")]
    own = [rrb.TimeSeriesView(origin=f"/errors/{k}", name=f"robots' own {k}")
           for k in style.ERR_KINDS]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin=f"/{style.MAP}", name="map"),
            rrb.Vertical(rrb.Tabs(*truth, name="truth"), rrb.Tabs(*own, name="robots")),
            rrb.TextLogView(origin=f"/{style.EVENTS}", name="events"),
            column_shares=[3, 2, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def send_default_blueprint(rec: rr.RecordingStream) -> None:
    """Send the default layout on ``rec`` (the world does, once, at start)."""
    rec.send_blueprint(default_blueprint(), make_active=True, make_default=True)
