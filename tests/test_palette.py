"""Controller colours: told apart from each other and from the reference path and cart."""

from __future__ import annotations

import itertools

import pytest

from mmctrl.reports.palette import (
    CART_HEX,
    CONTROLLER_COLOURS,
    CYCLE,
    MIN_DELTA_E,
    MIN_DELTA_E_REFERENCE,
    REFERENCE_HEX,
    controller_colour,
    delta_e,
)
from mmctrl.viz._scene import CART_COLOUR, REFERENCE_COLOUR, colour_hex

ALL = [*CONTROLLER_COLOURS.values(), *CYCLE]


def test_delta_e_matches_known_values() -> None:
    assert delta_e("#ffffff", "#ffffff") == 0.0
    assert delta_e("#000000", "#ffffff") == pytest.approx(100.0, abs=0.01)
    assert delta_e("#ff0000", "#00ff00") == pytest.approx(170.6, abs=0.5)


def test_reference_colours_are_those_the_replays_draw() -> None:
    assert colour_hex(REFERENCE_COLOUR) == REFERENCE_HEX
    assert colour_hex(CART_COLOUR) == CART_HEX


@pytest.mark.parametrize("colour", ALL)
def test_every_controller_colour_is_far_from_the_reference_path_and_cart(colour: str) -> None:
    assert delta_e(colour, REFERENCE_HEX) >= MIN_DELTA_E_REFERENCE
    assert delta_e(colour, CART_HEX) >= 20.0


def test_controller_colours_differ_from_each_other() -> None:
    assert len(set(ALL)) == len(ALL)
    for a, b in itertools.combinations(ALL, 2):
        assert delta_e(a, b) >= MIN_DELTA_E, (a, b, delta_e(a, b))


def test_ctc_is_not_green_and_unknown_controllers_cycle() -> None:
    assert controller_colour("ctc") != "#2ca02c"
    assert [controller_colour("mine", i) for i in range(len(CYCLE))] == list(CYCLE)
