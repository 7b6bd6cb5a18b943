"""Compile the numba kernels of later stages in a second process while the first stages run.

Only the first run after an install or an upgrade compiles (about 50 s of CPU for the whole job);
later runs load the kernels from numba's on-disk cache in a second or two. Compiling holds the GIL,
so it overlaps with real work only in another process: a spawned child compiles the tour kernels
(the largest share, its two-thread kick kernel included: pens from 5,000 points use it), then the
robot half's by planning a tiny drawing, while the parent stipples and compiles the path kernels.
Numba writes cache files atomically (temporary file, then rename), so the parent simply loads what
the child wrote. Nothing here changes any result: it only moves compile time onto an idle core.

The CLI starts it (:func:`start`); the pipeline waits (through :mod:`tspbot._prewarm`, so that it
need not import this module) before a stage that needs the child's kernels. The child runs each
stage's own ``warm_up``: :func:`tspbot.tour._solver.warm_up`, :func:`tspbot.path.optimize.warm_up`
and :func:`tspbot.pipeline.warm_up` (the robot half, by planning a tiny drawing). Library callers
who never call :func:`start` see no difference. Set ``TSPBOT_NO_PREWARM=1`` to switch it off.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import time
from typing import Any

from tspbot import _prewarm

__all__ = ["Prewarm", "active", "cache_is_cold", "start", "wait"]

# Modules whose kernels each stage compiles; a stage is cold when one of them has no valid cache.
STAGE_MODULES: dict[str, tuple[str, ...]] = {
    "tour": ("tspbot.tour._local_search", "tspbot.tour._crossings", "tspbot.tour._construct"),
    "path": ("tspbot.path._bezier_kernels", "tspbot.path._geom", "tspbot.path._dubins", "tspbot.geometry.bezier"),
    "plan": ("tspbot.robot._kin", "tspbot.motion._topp", "tspbot.motion._spline",
             "tspbot.export._numfmt_kernels"),
}

def cache_is_cold(stage: str) -> bool:
    """Whether numba has no valid cached kernel for some module of ``stage`` (source changed too).

    A module counts as cached when any of its cached kernels has an index entry for its current
    source; anything unexpected (a numba internal that moved) reads as "not cold".
    """
    from numba.core.caching import FunctionCache
    from numba.core.registry import CPUDispatcher

    for name in STAGE_MODULES[stage]:
        try:
            mod = importlib.import_module(name)
            kernels = [v for v in vars(mod).values()
                       if isinstance(v, CPUDispatcher) and isinstance(v._cache, FunctionCache)]
            if kernels and not any(k._cache._cache_file._load_index() for k in kernels):
                return True
        except Exception:
            return False
    return False


class Prewarm:
    """Handle on the compiling child: which stages it has finished."""

    def __init__(self, stages: tuple[str, ...], cell: str | None):
        ctx = mp.get_context("spawn")
        self.stages = stages
        self.events = {s: ctx.Event() for s in stages}
        self.failures = {s: ctx.Event() for s in stages}
        self.process = ctx.Process(target=_child, args=(stages, cell, self.events, self.failures),
                                   daemon=True, name="tspbot-prewarm")
        self.process.start()

    def pending(self, stage: str) -> bool:
        """Whether the child has ``stage`` still to compile (False once done, or if it died)."""
        ev = self.events.get(stage)
        return ev is not None and not ev.is_set() and self.process.is_alive()

    def failed(self, stage: str) -> bool:
        """Whether compiling ``stage`` raised in the child (the parent then compiles it in line)."""
        ev = self.failures.get(stage)
        return ev is not None and ev.is_set()

    def wait(self, stage: str, timeout: float = 600.0) -> None:
        """Block until the child has compiled ``stage``, died, or ``timeout`` seconds passed."""
        ev = self.events.get(stage)
        if ev is None:
            return
        end = time.monotonic() + timeout
        while not ev.wait(0.2):
            if not self.process.is_alive() or time.monotonic() > end:
                return

    def close(self) -> None:
        """Stop the child if it is still compiling (its cache files are written atomically)."""
        if self.process.is_alive():
            self.process.terminate()
        self.process.join(timeout=5)


def start(stages: tuple[str, ...] = ("tour", "plan"), *, cell: str | None = None) -> Prewarm | None:
    """Start compiling the cold ``stages`` in a child process; ``None`` when there is nothing to do.

    Nothing starts with one CPU, with ``TSPBOT_NO_PREWARM`` set, or when every stage is cached.
    ``cell`` is the work cell the robot half will use (its arm's kernels get compiled).
    """
    if os.environ.get("TSPBOT_NO_PREWARM") or (os.cpu_count() or 1) < 2:
        return None
    cold = tuple(s for s in stages if cache_is_cold(s))
    if not cold:
        return None
    try:
        pw = Prewarm(cold, cell)
    except Exception:  # no process support here: compile in line as before
        return None
    _prewarm.set_active(pw)
    return pw


def active() -> Prewarm | None:
    """The running prewarm started by :func:`start`, if any."""
    return _prewarm.active()  # type: ignore[return-value]


def wait(stage: str) -> None:
    """Wait for the child's ``stage`` kernels; returns at once when no prewarm runs."""
    _prewarm.wait(stage)


def stop() -> None:
    """Stop and forget the active prewarm (the CLI calls this when a command ends)."""
    pw = active()
    if pw is not None:
        pw.close()
        _prewarm.set_active(None)


def _child(stages: tuple[str, ...], cell: str | None, events: dict[str, Any],
           failures: dict[str, Any]) -> None:
    """Child entry point: compile each stage in order, flagging each when done, and when it failed."""
    import contextlib
    import io

    # the child's output is nobody's business: a failure only means the parent compiles in line
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        for stage in stages:
            try:
                if stage == "tour":
                    from tspbot.tour._solver import warm_up

                    warm_up(parallel=True)
                elif stage == "path":
                    from tspbot.path.optimize import warm_up

                    warm_up()
                elif stage == "plan":
                    from tspbot.pipeline import warm_up

                    warm_up(cell or "dual-ur5e")
            except BaseException:
                failures[stage].set()
            finally:
                events[stage].set()
