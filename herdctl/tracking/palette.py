"""One colour per controller, and the cattle's, wherever herdctl draws them: the report's figures,
``herdctl render``'s GIF (:mod:`herdctl.report`) and the Foxglove scenes of the MCAP logs
(:mod:`herdctl.tracking.foxglove`), so that a controller reads the same in each.

It lives in tracking, the lowest layer both the report and the loggers may import. A scene's drones take the
colour of the controller flying them (training scenes: ``rl``); cattle are one colour everywhere, a brown no
controller uses. The colours are the Okabe-Ito palette (grey for the random floor), told apart under the
common colour-vision deficiencies (Okabe and Ito 2008, "Color Universal Design"; Wong 2011, "Color
blindness", Nature Methods 8: 441). Colours are ``#rrggbb`` strings as matplotlib takes them; :func:`rgba`
gives Foxglove's ``Color`` fields (0..1).
"""

from __future__ import annotations

from types import MappingProxyType

# Controller name (conf/controller/<name>.yaml) -> its drones' colour.
CONTROLLER_COLOURS = MappingProxyType(
    {
        "rl": "#0072b2",  # blue: the learned policy
        "cbf": "#e69f00",  # orange: the CBF herder
        "strombom": "#009e73",  # bluish green: Strombom's shepherd
        "rush": "#cc79a7",  # reddish purple: the attacker
        "random": "#7f7f7f",  # grey: the floor
    }
)
# Controllers not named above take one of these, picked by the sum of the name's bytes (the same in every
# process, unlike Python's str hash).
EXTRA_COLOURS: tuple[str, ...] = ("#56b4e9", "#d55e00", "#f0e442", "#000000")
COW_COLOUR = "#8c542e"  # brown
# Figure elements that belong to no one controller (Figure 5 (h)'s medians and means): black.
INK_COLOUR = "#000000"


def controller_colour(controller: str) -> str:
    """The ``#rrggbb`` colour (lower case, as matplotlib writes it) of ``controller``, its name in
    ``episodes.csv`` and the scene topics; ``rl/best``-style names take their first part's."""
    name = controller.split("/")[0]
    known = CONTROLLER_COLOURS.get(name)
    if known is not None:
        return known
    return EXTRA_COLOURS[sum(name.encode()) % len(EXTRA_COLOURS)]


def rgba(colour: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """``"#rrggbb"`` as ``(r, g, b, a)`` in [0, 1], the form Foxglove's ``Color`` takes."""
    value = colour.lstrip("#")
    if len(value) != 6:
        raise ValueError(f"colour {colour!r} is not allowed: expected '#rrggbb'")
    r, g, b = (int(value[i : i + 2], 16) / 255.0 for i in (0, 2, 4))
    return (r, g, b, float(alpha))
