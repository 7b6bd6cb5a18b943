"""TSP-Bot: multi-colour TSP pen art from any image, and the robot motion that draws it.

Pipeline (data flows one way)::

    image -> colour -> stipple -> tour -> path -> Drawing -> export (SVG, G-code)
                                                        \\-> cell -> motion -> export (robot) / sim

Implements Song et al., "TSP-Bot: Robotic TSP Pen Art using High-DoF Manipulators".
"""

from __future__ import annotations

from tspbot._version import __version__
from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import (
    IKError,
    InputError,
    ParameterError,
    ReachabilityError,
    TspBotError,
    ValidationError,
)

__all__ = [
    "Drawing",
    "IKError",
    "InputError",
    "Layer",
    "ParameterError",
    "Pen",
    "ReachabilityError",
    "Stroke",
    "TspBotError",
    "ValidationError",
    "__version__",
]
