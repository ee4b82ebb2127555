"""The error types a user can act on; anything else escaping the CLI is a bug."""

from __future__ import annotations


class NavstackError(Exception):
    """Base class: bad input from a user, named by file and key."""


class ConfigError(NavstackError):
    """A stack config or its values are wrong (unknown key, wrong type, out of range)."""


class MapFormatError(NavstackError):
    """A ROS map yaml or its image cannot be read with map_server semantics."""


class CheckpointError(NavstackError):
    """A model checkpoint directory is missing, corrupt or does not match the network."""


class ScenarioError(NavstackError):
    """A scenario file or a world it names is invalid (unreachable goal, start in collision)."""


class FieldError(ConfigError):
    """One parameter's value is out of range; ``key`` names the field within its section.

    Raised by parameter dataclasses; the config reader prefixes the section path and the file,
    so ``FieldError("inflation_radius", "must be > 0, got -1")`` reads
    ``configs/x.yaml: costmap.plugins[1].inflation_radius must be > 0, got -1``.
    """

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"{key} {problem}")
        self.key = key
        self.problem = problem
