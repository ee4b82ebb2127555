"""navstack: a 2D navigation stack whose costmap can carry a learned-collision layer."""

from navstack.errors import (
    CheckpointError,
    ConfigError,
    MapFormatError,
    NavstackError,
    ScenarioError,
)

__version__ = "0.1.0"

__all__ = [
    "CheckpointError",
    "ConfigError",
    "MapFormatError",
    "NavstackError",
    "ScenarioError",
    "__version__",
]
