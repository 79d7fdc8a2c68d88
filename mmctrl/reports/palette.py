"""One colour per controller, shared by the figures and the 3-D replays.

The colours are told apart from each other and from the replays' reference path (green) and
reference cart (yellow) by their CIE76 colour difference (Delta E*ab in CIE L*a*b*, D65):
at least :data:`MIN_DELTA_E` between two controllers and :data:`MIN_DELTA_E_REFERENCE` from
the reference path (``tests/test_palette.py``). About 2.3 is a just noticeable difference.
"""

from __future__ import annotations

__all__ = [
    "CART_HEX",
    "CONTROLLER_COLOURS",
    "CYCLE",
    "MIN_DELTA_E",
    "MIN_DELTA_E_REFERENCE",
    "REFERENCE_HEX",
    "controller_colour",
    "delta_e",
    "hex_to_lab",
]

#: Fixed colours of the built-in controllers.
CONTROLLER_COLOURS: dict[str, str] = {
    "hsmnn": "#d62728",  # red
    "smnn": "#9467bd",  # purple
    "bsc": "#1f77b4",  # blue
    "ctc": "#17becf",  # cyan (not green: green is the reference path)
    "nn": "#ff7f0e",  # orange
}
#: Colours of other controllers (and of unnamed robots in a replay), in order.
CYCLE: tuple[str, ...] = ("#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#393b79")
#: The replays' reference path and reference cart (``mmctrl.viz._scene``), as ``#rrggbb``.
REFERENCE_HEX = "#1abf40"
CART_HEX = "#ffcc1a"
MIN_DELTA_E = 25.0
MIN_DELTA_E_REFERENCE = 40.0


def controller_colour(name: str, index: int = 0) -> str:
    """``#rrggbb`` of a controller (a fixed colour for the built-in ones).

    ``name``: the controller; ``index``: its position among the runs, which picks a
    colour for a controller that has no fixed one.
    """
    return CONTROLLER_COLOURS.get(name, CYCLE[index % len(CYCLE)])


def hex_to_lab(colour: str) -> tuple[float, float, float]:
    """CIE L*a*b* (D65) of an sRGB ``#rrggbb`` colour."""
    h = colour.strip().lstrip("#")
    if len(h) != 6:
        raise ValueError(f"colour must be '#rrggbb', got {colour!r}")
    rgb = [int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4)]
    lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in rgb]
    x = (0.4124 * lin[0] + 0.3576 * lin[1] + 0.1805 * lin[2]) / 0.95047
    y = 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]
    z = (0.0193 * lin[0] + 0.1192 * lin[1] + 0.9505 * lin[2]) / 1.08883

    def f(t: float) -> float:
        d = 6.0 / 29.0
        return t ** (1.0 / 3.0) if t > d**3 else t / (3.0 * d * d) + 4.0 / 29.0

    fx, fy, fz = f(x), f(y), f(z)
    return (116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz))


def delta_e(a: str, b: str) -> float:
    """CIE76 colour difference between two ``#rrggbb`` colours.

    ``a`` and ``b``: the two colours.
    """
    la, lb = hex_to_lab(a), hex_to_lab(b)
    return sum((p - q) ** 2 for p, q in zip(la, lb, strict=True)) ** 0.5
