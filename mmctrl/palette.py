"""One colour per controller, shared by the figures and the 3-D replays."""

from __future__ import annotations

__all__ = ["controller_colour"]

_COLOURS = {
    "hsmnn": "#d62728",
    "smnn": "#9467bd",
    "bsc": "#1f77b4",
    "ctc": "#2ca02c",
    "nn": "#ff7f0e",
}
_CYCLE = ("#17becf", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22")


def controller_colour(name: str, index: int = 0) -> str:
    """``#rrggbb`` of a controller (a fixed colour for the built-in ones)."""
    return _COLOURS.get(name, _CYCLE[index % len(_CYCLE)])
