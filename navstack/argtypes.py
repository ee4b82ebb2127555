"""argparse types of the command line: each refuses a bad value with a one-line usage error."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from navstack.limits import MAX_ORIENTATIONS


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text[:40]}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def seed_int(text: str) -> int:
    """argparse type: a seed, an integer in [0, 2**64 - 1]."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 2**64 - 1:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**64 - 1], got {text[:40]}")
    return value


def bounded_float(low: float, high: float) -> Callable[[str], float]:
    """argparse type: a finite number in [low, high]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not low <= value <= high:  # NaN fails too
            raise argparse.ArgumentTypeError(
                f"must be a number in [{low:g}, {high:g}], got {text[:40]}"
            )
        return value

    return parse


def orientations(text: str) -> int:
    """argparse type: a segmentation's orientation count, 1 to MAX_ORIENTATIONS."""
    value = positive_int(text)
    if value > MAX_ORIENTATIONS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_ORIENTATIONS}, got {text}")
    return value


__all__ = ["bounded_float", "orientations", "positive_int", "seed_int"]
