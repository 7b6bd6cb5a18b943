"""The running compile-ahead child, as the stages see it (:mod:`tspbot._jit` starts it).

A leaf module: the pipeline asks it whether a stage's kernels are still being compiled elsewhere,
and waits for them, without importing :mod:`tspbot._jit` (which imports the pipeline's stages to
compile them).
"""

from __future__ import annotations

from typing import Any, Protocol

__all__ = ["Handle", "active", "set_active", "wait"]


class Handle(Protocol):
    """What the stages use of a running prewarm (:class:`tspbot._jit.Prewarm`)."""

    def pending(self, stage: str) -> bool: ...

    def wait(self, stage: str, timeout: float = ...) -> None: ...


_active: Any = None


def set_active(handle: Handle | None) -> None:
    """Make ``handle`` the running prewarm (``None``: none runs)."""
    global _active
    _active = handle


def active() -> Handle | None:
    """The running prewarm, if any."""
    return _active


def wait(stage: str) -> None:
    """Wait for the running prewarm's ``stage`` kernels; returns at once when none runs."""
    if _active is not None:
        _active.wait(stage)
