"""sims.geometry.Part.distance: metres from a point to a part's outline."""

from __future__ import annotations

import math

import pytest

from sims.geometry import box, cylinder, transform


@pytest.mark.parametrize(
    ("x", "y", "expected"),
    [
        (0.0, 0.0, 0.0),  # inside
        (1.0, 0.25, 0.0),  # on an edge
        (1.5, 0.0, 0.5),  # beside an edge
        (1.3, 0.55, math.hypot(0.3, 0.3)),  # beyond a corner
        (0.2, -0.75, 0.5),  # below the bottom edge
    ],
)
def test_distance_to_a_box(x: float, y: float, expected: float) -> None:
    part = box("top", 0.0, 0.0, 2.0, 0.5, 0.7, 0.75)
    assert part.distance(x, y) == pytest.approx(expected, abs=1e-12)


def test_distance_to_a_rotated_box_and_a_circle() -> None:
    # a 1 x 0.2 m box turned a quarter: it spans y in [-0.5, 0.5], x in [-0.1, 0.1]
    part = transform(box("leaf", 0.0, 0.0, 1.0, 0.2, 0.0, 2.0), 2.0, 1.0, math.pi / 2)
    assert part.distance(2.0, 1.4) == pytest.approx(0.0, abs=1e-9)
    assert part.distance(2.5, 1.0) == pytest.approx(0.4, abs=1e-9)
    leg = cylinder("leg", 1.0, 1.0, 0.1, 0.0, 0.7)
    assert leg.distance(1.0, 1.05) == 0.0
    assert leg.distance(1.5, 1.0) == pytest.approx(0.4)


def test_distance_is_the_same_for_either_winding_and_has_no_inside_without_area() -> None:
    from sims.geometry import Part

    square = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
    for points in (square, square[::-1]):
        part = Part("s", "polygon", points, 0.0, 1.0)
        assert part.distance(0.5, 0.5) == 0.0 and part.distance(2.0, 0.5) == pytest.approx(1.0)
    flat = box("flat", 0.0, 0.0, 1.0, 0.0, 0.0, 1.0)  # zero width: a segment
    assert flat.distance(5.0, 0.0) == pytest.approx(4.5)
    assert flat.distance(0.0, 0.3) == pytest.approx(0.3)
