"""Documented bounds on what input may ask for, checked before anything is allocated.

A file that asks for more (a map of a billion cells, a YAML alias bomb, a rollout of a million
steps) ends with a one-line error naming the file and the key, never an out-of-memory crash.
The values are listed in README.md ("Bad input"); raise them here if a real use needs more.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib

from navstack.errors import FieldError

#: Cells of a map, also after resampling to a model's resolution (2048 x 2048: about
#: 100 x 100 m at 5 cm). The planner's graph needs about 300 bytes a cell.
MAX_MAP_CELLS = 2048 * 2048
#: Pixels of a map image, checked from its header before it is decoded.
MAX_IMAGE_PIXELS = MAX_MAP_CELLS
#: |x| and |y| (metres) of a map origin, a start or a goal.
MAX_COORDINATE = 1.0e6
#: Runs of one scenario invocation.
MAX_RUNS = 100_000
#: Control cycles of one run (time_limit * control_rate).
MAX_STEPS_PER_RUN = 100_000
#: Orientations of a segmentation (the learned layer's ``orientations``).
MAX_ORIENTATIONS = 64
#: Integration steps of one DWA rollout (sim_time / sim_dt) and steps x samples in all.
MAX_ROLLOUT_STEPS = 1_000
MAX_ROLLOUT_POINTS = 2_000_000
#: Metres of a sensor range (laser, obstacle layer marking and clearing).
MAX_RANGE = 100.0
#: Beams of one laser scan.
MAX_LASER_BEAMS = 10_000
#: SGD steps of one online update (the learned layer's ``online_steps``).
MAX_ONLINE_STEPS = 10_000
#: Bytes of a YAML file (config, scenario, map yaml, checkpoint config.yml).
MAX_YAML_BYTES = 1 << 20
#: Nesting depth of YAML collections.
MAX_YAML_DEPTH = 32
#: YAML nodes after alias expansion (what a reader would walk if it copied every alias).
MAX_YAML_NODES = 100_000
#: Bytes of one line of an experience store (a longer one is skipped as torn).
MAX_EXPERIENCE_LINE = 1 << 16
#: Bytes of a checkpoint's model.pkl and of a memory.npz once decompressed.
MAX_WEIGHTS_BYTES = 256 << 20
MAX_MEMORY_BYTES = 1 << 30
#: Characters of an offending value quoted in an error message.
MAX_QUOTE = 60

_repr = reprlib.Repr()
_repr.maxstring = MAX_QUOTE
_repr.maxother = MAX_QUOTE
_repr.maxlist = _repr.maxtuple = _repr.maxdict = _repr.maxset = 6
_repr.maxlevel = 3


def quote(value: object) -> str:
    """A short ``repr`` of ``value`` for an error message: at most about MAX_QUOTE
    characters, however big or deep the value is."""
    text = _repr.repr(value)
    if len(text) > MAX_QUOTE + 10:
        text = text[:MAX_QUOTE] + "..."
    return text


def is_finite_number(value: object) -> bool:
    """True for an int or float (not a bool) that is finite."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int too large for a float
        return False


def check_finite_fields(obj: object) -> None:
    """FieldError for the first float (or float in a tuple) field of a dataclass that is NaN
    or infinite: ``> 0`` checks alone let infinity through."""
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        items = value if isinstance(value, tuple) else (value,)
        for v in items:
            if isinstance(v, float) and not math.isfinite(v):
                raise FieldError(f.name, f"must be a finite number, got {quote(value)}")


__all__ = [
    "MAX_COORDINATE",
    "MAX_EXPERIENCE_LINE",
    "MAX_IMAGE_PIXELS",
    "MAX_LASER_BEAMS",
    "MAX_MAP_CELLS",
    "MAX_MEMORY_BYTES",
    "MAX_ONLINE_STEPS",
    "MAX_ORIENTATIONS",
    "MAX_QUOTE",
    "MAX_RANGE",
    "MAX_ROLLOUT_POINTS",
    "MAX_ROLLOUT_STEPS",
    "MAX_RUNS",
    "MAX_STEPS_PER_RUN",
    "MAX_WEIGHTS_BYTES",
    "MAX_YAML_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "check_finite_fields",
    "is_finite_number",
    "quote",
]
