"""Names and sizes of the collision networks, without torch: what a checkpoint's config may say.

:mod:`navstack.learning.models` builds the networks; this module only knows their canonical
names and the receptive fields they accept, so a checkpoint's ``config.yml`` can be read (and
refused) by a process that never imports torch.
"""

from __future__ import annotations

import difflib
import re

from navstack.errors import ConfigError
from navstack.limits import quote

#: Canonical model_type names accepted by :func:`build_model`.
MODEL_TYPES: tuple[str, ...] = ("dilated_fcn_lenet", "lenet", "fcn_lenet", "student")

#: Smallest input size: fc1's kernel k = n / 4 - 3 must be at least 1.
MIN_INPUT_SIZE = 16
#: Largest receptive field a checkpoint may claim (the paper's is 60).
MAX_INPUT_SIZE = 1024


def check_input_size(n: object) -> int:
    """The receptive field ``n`` as an int; ConfigError unless n is an int, n % 4 == 0, n >= 16."""
    if isinstance(n, bool) or not isinstance(n, int):
        raise ConfigError(f"input_size must be an integer divisible by 4, got {quote(n)}")
    if n > MAX_INPUT_SIZE:
        raise ConfigError(f"input_size must be <= {MAX_INPUT_SIZE}, got {quote(n)}")
    if n % 4 != 0 or n < MIN_INPUT_SIZE:
        raise ConfigError(
            f"input_size must be divisible by 4 and >= {MIN_INPUT_SIZE} "
            f"(fc1 kernel n/4 - 3 >= 1), got {n}"
        )
    return n


def canonical_model_type(name: object) -> str:
    """The canonical model_type for ``name``, accepting the spellings other code uses.

    Case, ``_``, ``-`` and spaces are ignored; a name mentioning ``dilat`` is the dilated
    network (``DilatedFCNLeNet``, ``dilated``, ``dilated_fcn``), then one mentioning ``fcn``,
    ``upsampl`` or ``bilinear`` is the FCN LeNet, then ``lenet`` / ``patch`` the patch LeNet.
    Anything else is a ConfigError listing the valid names.
    """
    if isinstance(name, str):
        key = re.sub(r"[^a-z0-9]", "", name.lower())
        if "student" in key or "distil" in key:
            return "student"
        if "dilat" in key:
            return "dilated_fcn_lenet"
        if any(t in key for t in ("fcn", "upsampl", "bilinear")):
            return "fcn_lenet"
        if "lenet" in key or "patch" in key:
            return "lenet"
    close = difflib.get_close_matches(quote(name), MODEL_TYPES, n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    raise ConfigError(
        f"model_type: unknown model {quote(name)}{hint}; expected one of {', '.join(MODEL_TYPES)}"
    )
