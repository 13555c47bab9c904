"""One colour per controller, and the cattle's, for every picture herdctl draws: the report's figures and GIF
(:mod:`herdctl.report`) and the Foxglove scenes in MCAP logs (:mod:`herdctl.tracking.foxglove`).

It lives in tracking, the lowest layer both the report and the loggers may import. Colours are hex RGB
strings as matplotlib takes them; :func:`rgba` gives Foxglove's ``Color`` fields (0..1). The paper draws the
learned drones green and the cattle red (its Figures 1 and 5); the other controllers take distinct colours of
matplotlib's ``tab10`` cycle (Hunter, "Matplotlib: A 2D graphics environment", 2007), none of them red.
"""

from __future__ import annotations

from types import MappingProxyType

# Controller name (conf/controller/<name>.yaml) -> its drones' colour.
CONTROLLER_COLOURS = MappingProxyType(
    {
        "rl": "#2ca02c",  # green, as the paper draws its learned drones
        "cbf": "#1f77b4",  # blue
        "strombom": "#9467bd",  # purple
        "rush": "#ff7f0e",  # orange
        "random": "#7f7f7f",  # grey
    }
)
# A controller not listed above (a new one) draws in this colour.
OTHER_CONTROLLER_COLOUR = "#8c564b"  # brown
COW_COLOUR = "#d62728"  # red, as the paper draws its cattle


def controller_colour(controller: str) -> str:
    """The hex colour of ``controller``'s drones (``rl/best``-style names take their first part's)."""
    return CONTROLLER_COLOURS.get(controller.split("/")[0], OTHER_CONTROLLER_COLOUR)


def rgba(colour: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """``"#rrggbb"`` as ``(r, g, b, a)`` in [0, 1] (Foxglove's ``Color``)."""
    text = colour.lstrip("#")
    if len(text) != 6:
        raise ValueError(f"colour {colour!r} is not allowed: expected '#rrggbb'")
    r, g, b = (int(text[i : i + 2], 16) / 255.0 for i in (0, 2, 4))
    return (r, g, b, float(alpha))
