"""Runs and background jobs of ``tspbot gui``, independent of the web framework.

A **run** is one folder under the runs directory, named ``<id>-<slug>`` where ``id`` is a fresh
random hex id and ``slug`` is :func:`tspbot.names.slug` of the image's name, so no user text ever
becomes a path by itself. A run folder holds::

    run.json          what the app knows of the run (options, state, error, timings)
    image.<ext>       the uploaded image, as uploaded (after the checks of :func:`check_upload`)
    palette.toml      the pens edited in the page, when the run uses them
    live/             the stage pictures shown while the run works (channels, stipples, tours,
                      preview)
    art/              a ``tspbot art`` output folder (manifest, staging, ``.cache`` stage cache)
    plan/             a ``tspbot plan`` output folder, once planned
    gcode-<profile>/  ``tspbot export gcode`` output folders

Two tabs never share a folder, and every writer under ``art/``, ``plan/`` and ``gcode-*`` is the
library's own (:func:`tspbot.fsutil.output_dir`), so a cancelled or failed job leaves the previous
outputs (or none) whole. A run made from another run (a parameter changed) starts with hard links to
that run's stage cache, so the pipeline reruns only the stages whose inputs changed.

A **job** is one call of the library in the job queue's worker thread, with its events (progress
lines, stage pictures, the end) kept for every listener. Cancellation: the progress callback raises
:class:`JobCancelled` at the next stage boundary (the pipeline reports after every stage); it
derives from ``BaseException``, like ``KeyboardInterrupt``, so no ``except Exception`` inside the
library swallows it, and the library's staging cleans up exactly as after Ctrl-C.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import queue
import re
import secrets
import shutil
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.errors import InputError, ParameterError, TspBotError, os_error_message
from tspbot.names import check_name, slug
from tspbot.progress import ArtEstimate, Rates, drawn_pens

__all__ = [
    "DEFAULT_MAX_UPLOAD_BYTES",
    "UPLOAD_FORMATS",
    "Job",
    "JobCancelled",
    "JobQueue",
    "Run",
    "RunStore",
    "check_upload",
    "error_line",
]

#: Image formats accepted from the page (Pillow's format names) and the suffix each is stored under.
UPLOAD_FORMATS = {"PNG": ".png", "JPEG": ".jpg", "TIFF": ".tif", "BMP": ".bmp", "GIF": ".gif",
                  "WEBP": ".webp"}
#: Largest upload accepted by default (the library's own file limit is larger: 512 MiB).
DEFAULT_MAX_UPLOAD_BYTES = 64 * 2**20
_RUN_ID = re.compile(r"^[0-9a-f]{12}-[A-Za-z0-9._-]{1,48}$")
_RUN_ID_LEN = 12
#: Seconds per stipple of each stage on 2 shared cores (Starry Night at 20,000 points, `tspbot art`
#: beside other jobs), the estimate before a run of this server has measured its own.


class JobCancelled(BaseException):
    """Raised by a job's progress callback once the job is cancelled (a stage boundary)."""


def error_line(exc: BaseException) -> str:
    """The one line the CLI prints for ``exc`` (see ``tspbot.cli._Group.invoke``)."""
    if isinstance(exc, TspBotError):
        return f"error: {exc}"
    if isinstance(exc, MemoryError):
        return ("error: out of memory: this job needs more memory than the machine has; use fewer "
                "--points, a smaller canvas or a smaller image")
    if isinstance(exc, OSError):
        return f"error: {os_error_message(exc)}"
    if isinstance(exc, OverflowError):
        return (f"error: a number is too large to compute with ({exc}); use values of an ordinary "
                "size")
    return f"internal error: {type(exc).__name__}: {exc} (see the server's log for the traceback)"


# --- uploads -----------------------------------------------------------------------------------
def mib(n: int) -> str:
    """A byte count in MiB, to three significant figures."""
    return f"{n / 2**20:.3g} MiB"


def check_upload(data: bytes, *, max_bytes: int = DEFAULT_MAX_UPLOAD_BYTES,
                 max_pixels: int | None = None) -> tuple[str, int, int]:
    """Check an uploaded file before any work: size, image type and pixel count from its header.

    Returns ``(suffix, width, height)``. Raises :class:`InputError` with the message the page shows.
    The full decode (truncation, colour profiles) is :func:`tspbot.imageio.load_image`'s, at run
    time.
    """
    from PIL import Image, UnidentifiedImageError

    from tspbot.imageio import DEFAULT_MAX_PIXELS

    limit_px = DEFAULT_MAX_PIXELS if max_pixels is None else max_pixels
    if not data:
        raise InputError("the file is empty (0 bytes)")
    if len(data) > max_bytes:
        raise InputError(f"the file is {mib(len(data))}, above the upload limit of "
                         f"{mib(max_bytes)}; "
                         "choose a smaller image")
    try:
        with Image.open(io.BytesIO(data)) as im:  # reads the header only
            fmt, (w, h) = im.format, im.size
    except UnidentifiedImageError:
        raise InputError("the file is not an image that can be read (PNG, JPEG, TIFF, BMP, GIF, "
                         "WebP)") from None
    except (OSError, SyntaxError, ValueError, EOFError) as exc:
        raise InputError(f"cannot read the image: it is damaged ({exc})") from None
    if fmt not in UPLOAD_FORMATS:
        raise InputError(f"{fmt} images are not accepted; use PNG, JPEG, TIFF, BMP, GIF or WebP")
    if w * h == 0:
        raise InputError(f"the image has no pixels ({w} x {h})")
    if w * h > limit_px:
        raise InputError(f"the image is {w * h / 1e6:.3g} megapixels, above the limit of "
                         f"{limit_px / 1e6:.3g}; choose a smaller image")
    return UPLOAD_FORMATS[fmt], int(w), int(h)


# --- runs --------------------------------------------------------------------------------------
@dataclass
class Run:
    """One run folder and its ``run.json``."""

    id: str
    folder: Path
    meta: dict[str, Any]
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def save(self) -> None:
        with self._lock:
            fsutil.write_json(self.folder / "run.json", self.meta)

    def update(self, **fields: Any) -> None:
        """Change fields of ``run.json`` and write it (from a job's or a request's thread)."""
        with self._lock:
            self.meta.update(fields)
            fsutil.write_json(self.folder / "run.json", self.meta)

    def summary(self) -> dict[str, Any]:
        """What the page lists: the metadata plus the outputs that exist."""
        with self._lock:
            out = json.loads(json.dumps(self.meta))
        art = self.folder / "art"
        out["outputs"] = {
            "art": sorted(p.name for p in art.iterdir()
                          if p.is_file() and not p.name.startswith("."))
            if (art / "report.json").is_file() else [],
            "plan": sorted(p.name for p in (self.folder / "plan").iterdir()
                           if not p.name.startswith("."))
            if (self.folder / "plan" / "report.json").is_file() else [],
            "gcode": sorted(p.name for p in self.folder.glob("gcode-*") if p.is_dir()),
            "gcode_files": sorted(f"{p.parent.name}/{p.name}"
                                  for p in self.folder.glob("gcode-*/*.gcode") if p.is_file()),
            "programs": sorted(p.name for p in (self.folder / "plan" / "programs").glob("*")
                               if p.is_file()) if (self.folder / "plan" / "report.json").is_file()
            else [],
            "live": sorted(p.name for p in (self.folder / "live").glob("*.png")),
        }
        rep = art / "report.json"
        if rep.is_file():
            with contextlib.suppress(OSError, ValueError):
                r = json.loads(rep.read_text(encoding="utf-8"))
                fid = (r.get("fidelity") or {})
                out["figures"] = {
                    "points": r.get("totals", {}).get("points"),
                    "tour_length_m": round(r.get("totals", {}).get("tour_length_mm", 0) / 1000, 2),
                    "canvas_mm": r.get("canvas_mm"),
                    "wall_s": r.get("totals", {}).get("wall_s"),
                    "delta_e_mean": fid.get("delta_e_mean") if isinstance(fid, dict) else None,
                    "pens": [{"name": p.get("name"), "color": p.get("color"),
                              "width_mm": p.get("width_mm")}
                             for p in r.get("palette", {}).get("pens", [])],
                }
        return out


class RunStore:
    """The runs directory: creates run folders, lists them after a restart, resolves requests.

    Every path a request names goes through :meth:`get` (the id's form and the folder's existence)
    and :meth:`file` (resolved, inside the run folder, a regular file, no hidden parts).
    """

    def __init__(self, root: str | os.PathLike[str]):
        self.root = Path(root).absolute()
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._runs: dict[str, Run] = {}
        self._load()

    def _load(self) -> None:
        for folder in sorted(self.root.iterdir()):
            if not folder.is_dir() or not _RUN_ID.match(folder.name):
                continue
            try:
                meta = json.loads((folder / "run.json").read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            if not isinstance(meta, dict) or meta.get("id") != folder.name:
                continue
            run = Run(folder.name, folder, meta)
            for key in ("state", "plan_state"):
                if meta.get(key) in ("queued", "running"):  # its job ended with the old server
                    meta[key] = "interrupted"
                    meta["error" if key == "state" else "plan_error"] = \
                        "the server stopped while this run worked; run it again"
                    with contextlib.suppress(OSError):
                        run.save()
            self._runs[run.id] = run

    def create(self, image: bytes, image_name: str, suffix: str, options: dict[str, Any], *,
               parent: Run | None = None, palette_toml: str | None = None) -> Run:
        """A new run folder holding the image (and the page's palette), its cache seeded from
        ``parent``'s."""
        stem = slug(Path(str(image_name)).stem, "image")[:36]
        with self._lock:
            while True:
                rid = f"{secrets.token_hex(_RUN_ID_LEN // 2)}-{stem}"
                if rid not in self._runs and not (self.root / rid).exists():
                    break
            folder = self.root / rid
            folder.mkdir()
            fsutil.write_bytes(folder / f"image{suffix}", image)
            if palette_toml is not None:
                fsutil.write_text(folder / "palette.toml", palette_toml)
            if parent is not None:
                _seed_cache(parent.folder / "art" / ".cache", folder / "art" / ".cache")
            meta = {"id": rid, "name": str(image_name)[:200], "created": time.time(),
                    "image": f"image{suffix}", "options": options,
                    "parent": parent.id if parent is not None else None,
                    "state": "queued", "error": None}
            run = Run(rid, folder, meta)
            run.save()
            self._runs[rid] = run
        return run

    def list(self) -> list[Run]:
        with self._lock:
            return sorted(self._runs.values(), key=lambda r: r.meta.get("created", 0), reverse=True)

    def get(self, run_id: str) -> Run:
        if not isinstance(run_id, str) or not _RUN_ID.match(run_id):
            raise KeyError(run_id)
        with self._lock:
            return self._runs[run_id]

    def file(self, run: Run, rel: str) -> Path:
        """The regular file ``rel`` inside ``run``'s folder; :class:`KeyError` for anything else
        (absolute, ``..``, hidden parts such as ``.cache``, links out of the folder, folders)."""
        parts = Path(rel).parts
        if not rel or Path(rel).is_absolute() or any(p in ("", ".", "..") or p.startswith(".")
                                                     for p in parts):
            raise KeyError(rel)
        base = run.folder.resolve()
        target = (base / rel).resolve()
        if not target.is_relative_to(base) or not target.is_file():
            raise KeyError(rel)
        return target

    def zip_bytes(self, run: Run, folder: str | None = None) -> bytes:
        """Every output of the run (not the cache, staging or manifests) as one zip, under a folder
        named by the run's id; or only the run's subfolder ``folder`` (a name the server chose,
        such as ``plan/rosbag2_plan``), under its own name, so that it unzips to that folder.
        :class:`KeyError` when the folder is not there."""
        import zipfile

        base = run.folder.resolve()
        root = base if folder is None else (base / folder).resolve()
        if not root.is_dir() or not root.is_relative_to(base) or root.is_symlink():
            raise KeyError(folder)
        top = run.id if folder is None else root.name
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=6) as z:
            for p in sorted(root.rglob("*")):
                rel = p.relative_to(base)
                if any(part.startswith(".") for part in rel.parts) or rel.parts[0] == "live":
                    continue
                if p.is_file() and not p.is_symlink() and p.resolve().is_relative_to(root):
                    z.write(p, f"{top}/{p.relative_to(root).as_posix()}")
        return buf.getvalue()


def _seed_cache(src: Path, dst: Path) -> None:
    """Hard links (copies across file systems) of a run's cache entries: unchanged stages hit."""
    if not src.is_dir():
        return
    dst.mkdir(parents=True, exist_ok=True)
    for p in src.glob("*.npz"):
        if p.is_file() and not p.is_symlink():
            try:
                os.link(p, dst / p.name)
            except OSError:
                with contextlib.suppress(OSError):
                    shutil.copyfile(p, dst / p.name)


def palette_toml_from_pens(pens: Any) -> str:
    """The palette TOML of pens edited in the page (``[{name, color, width_mm}]``), validated as a
    palette file is (:func:`tspbot.colour.palette.parse_palette`)."""
    import tomllib

    from tspbot.colour.palette import palette_to_toml, parse_palette
    from tspbot.drawing import Pen

    if not isinstance(pens, list) or not pens:
        raise ParameterError("the palette has no pens; add at least one pen")
    objs = []
    for i, p in enumerate(pens, 1):
        if not isinstance(p, dict):
            raise ParameterError(f"pen #{i} must be an object with name, color and width_mm")
        name = check_name(p.get("name"), "pen")
        width = p.get("width_mm", 0.3)
        if isinstance(width, bool) or not isinstance(width, (int, float)) \
                or not math.isfinite(width):
            raise ParameterError(f"pen {name!r}: width_mm must be a number of mm, got {width!r}")
        color = p.get("color")
        if not isinstance(color, str) or not re.fullmatch(r"#[0-9a-fA-F]{6}", color):
            raise ParameterError(f"pen {name!r}: colour {color!r} is not a hex colour like "
                                 "\"#00a0e0\"")
        objs.append(Pen(name, color.lower(), float(width)))
    text = palette_to_toml(objs, comments=["pens edited in tspbot gui"])
    parse_palette(tomllib.loads(text), source="from the page")  # every check of a palette file
    return text


# --- jobs --------------------------------------------------------------------------------------
@dataclass
class Job:
    """One background call of the library; ``events`` is the history every listener replays."""

    id: str
    run_id: str
    kind: str
    work: Callable[[Job], dict[str, Any] | None]
    finish: Callable[[Job], None] | None = None
    state: str = "queued"
    events: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None
    result: dict[str, Any] | None = None
    created: float = field(default_factory=time.time)
    started: float | None = None
    finished: float | None = None
    _cancel: threading.Event = field(default_factory=threading.Event)
    _cond: threading.Condition = field(default_factory=threading.Condition)

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def emit(self, kind: str, **data: Any) -> None:
        """Add an event; wakes everyone waiting in :meth:`wait_events`."""
        with self._cond:
            ev = {"seq": len(self.events), "type": kind, "t": round(time.time() - self.created, 3),
                  **data}
            self.events.append(ev)
            self._cond.notify_all()

    def check(self) -> None:
        """Raise :class:`JobCancelled` when cancelled (called at stage boundaries)."""
        if self._cancel.is_set():
            raise JobCancelled

    def wait_events(self, since: int, timeout: float) -> tuple[list[dict[str, Any]], bool]:
        """Events from index ``since`` (waiting up to ``timeout`` for one), and whether the job
        has ended."""
        with self._cond:
            if len(self.events) <= since and not self._ended():
                self._cond.wait(timeout)
            return list(self.events[since:]), self._ended()

    def _ended(self) -> bool:
        # the "end" event, not the state: the state changes a moment before "end" is emitted
        return bool(self.events) and self.events[-1]["type"] == "end"

    def snapshot(self) -> dict[str, Any]:
        """State, error and the last event (without the result a run's summary already holds)."""
        with self._cond:
            last = dict(self.events[-1]) if self.events else None
            if last is not None:
                last.pop("result", None)
            return {"id": self.id, "run": self.run_id, "kind": self.kind, "state": self.state,
                    "error": self.error, "events": len(self.events), "last": last}


class JobQueue:
    """Jobs run one at a time (the pipeline already uses every core), in order, in a worker
    thread."""

    def __init__(self) -> None:
        self._jobs: dict[str, Job] = {}
        self._queue: queue.Queue[Job | None] = queue.Queue()
        self._lock = threading.Lock()
        self._worker = threading.Thread(target=self._loop, name="tspbot-gui-jobs", daemon=True)
        self._worker.start()

    def submit(self, run_id: str, kind: str, work: Callable[[Job], dict[str, Any] | None],
               finish: Callable[[Job], None] | None = None) -> Job:
        """Queue ``work(job)``; ``finish(job)`` runs after it in every case (also when the job was
        cancelled before it started), before the job's last event."""
        job = Job(secrets.token_hex(8), run_id, kind, work, finish)
        with self._lock:
            self._jobs[job.id] = job
        job.emit("queued", position=self._queue.qsize())
        self._queue.put(job)
        return job

    def get(self, job_id: str) -> Job:
        with self._lock:
            return self._jobs[job_id]

    def active(self) -> list[Job]:
        with self._lock:
            return [j for j in self._jobs.values() if j.state in ("queued", "running")]

    def cancel(self, job_id: str) -> Job:
        job = self.get(job_id)
        job._cancel.set()
        job.emit("cancelling")
        return job

    def close(self, timeout: float = 5.0) -> None:
        """Cancel everything and stop the worker (at the running job's next stage boundary)."""
        for j in self.active():
            j._cancel.set()
        self._queue.put(None)
        self._worker.join(timeout)

    def _loop(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            self._run(job)

    def _run(self, job: Job) -> None:
        with job._cond:
            if job._cancel.is_set():
                job.state = "cancelled"
        if job.state == "cancelled":
            job.finished = time.time()
            self._finish(job)
            job.emit("end", state="cancelled", error=None)
            return
        job.state, job.started = "running", time.time()
        job.emit("started")
        try:
            result = job.work(job)
            state, job.result = "done", result
        except JobCancelled:
            state = "cancelled"
        except KeyboardInterrupt:
            state = "cancelled"
        except BaseException as exc:  # every failure becomes the job's one line
            state, job.error = "failed", error_line(exc)
            if not isinstance(exc, TspBotError):
                traceback.print_exc(file=sys.stderr)
        job.finished = time.time()
        with job._cond:
            job.state = state
        self._finish(job)
        job.emit("end", state=state, error=job.error, result=job.result)

    @staticmethod
    def _finish(job: Job) -> None:
        if job.finish is None:
            return
        try:
            job.finish(job)
        except Exception:  # bookkeeping must not hide the job's own end
            traceback.print_exc(file=sys.stderr)


# --- the art job's progress: stages, estimates, live pictures ------------------------------------
class ArtProgress:
    """The art job's progress callback: turns each stage line of :func:`tspbot.pipeline.art` into an
    event with the share of the estimated work done, the next stage with its estimated time and the
    time remaining; has the stage's picture painted into ``live/``; and raises
    :class:`JobCancelled` once the job is cancelled.

    The pictures come from :meth:`on_stage`, ``art()``'s stage hook (a
    :class:`tspbot.pipeline.StageEvent` after each stage line), and are painted there, in the
    pipeline's thread (:class:`Painter`).
    """

    def __init__(self, job: Job, live_dir: Path, rates: Rates, points_hint: int | None):
        self.job, self.rates = job, rates
        self.est = ArtEstimate(rates, points_hint)
        self.t0 = self.est.t0
        self.painter = Painter(job, live_dir, self.t0)

    @property
    def first_preview_s(self) -> float | None:
        """Seconds from the start to the first preview of the drawing (the first pen's path)."""
        return self.painter.first_preview_s

    @property
    def full_preview_s(self) -> float | None:
        """Seconds from the start to the first preview with every pen's path."""
        return self.painter.full_preview_s

    @property
    def fraction(self) -> float:
        """The share of the estimated work done so far (never decreasing)."""
        return self.est.fraction

    @property
    def counts(self) -> dict[str, int]:
        return self.est.counts

    def __call__(self, msg: str) -> None:
        self.job.check()
        stage = self.est.line(msg)
        nxt, nxt_s = self.est.next_stage(stage)
        self.job.emit("stage" if stage else "log", stage=stage, message=msg.rstrip(),
                      elapsed_s=round(self.est.elapsed_s(), 2), fraction=round(self.est.fraction, 3),
                      remaining_s=round(self.est.remaining_s(), 1), next=nxt,
                      next_s=None if nxt_s is None else round(nxt_s, 1))
        self.job.check()

    # --- pictures --------------------------------------------------------------------------------
    def on_stage(self, ev: Any) -> None:
        """``art()``'s stage hook: paint the stage's picture (never a reason to fail the job)."""
        try:
            self._capture(ev)
        except Exception:  # a picture is never a reason to fail the job
            traceback.print_exc(file=sys.stderr)

    def _capture(self, ev: Any) -> None:
        self.est.stage_event(ev)
        stage, sep = ev.stage, ev.separation
        drawn = drawn_pens(sep, ev.counts)
        pens = [sep.pens[k] for k in drawn]
        if stage == "colour":
            self.painter.channels(sep)
        elif stage == "stipple":
            h, w = np.shape(sep.channels)[1:]
            self.painter.stipples(pens, list(ev.stipples_px or []), (w, h), sum(ev.counts))
        elif stage == "tour" and ev.canvas_mm is not None:
            self.painter.tours(pens, list(ev.tours_mm or []), ev.canvas_mm)
        elif stage == "path" and ev.canvas_mm is not None and ev.layers:
            self.painter.preview(list(ev.layers), ev.canvas_mm, complete=len(ev.layers) >= len(pens))


class Painter:
    """Paints a job's stage pictures into ``live/`` and announces each with a ``picture`` event.

    It paints in the caller's thread, the pipeline's, between two stages: a picture takes a
    fraction of a second, while a painting thread would get the GIL only between the tour solver's
    kick batches (its kernels hold the GIL) and showed the first drawing seconds after its path was
    done. Each stage event brings every pen finished so far; only the new pens are drawn, each on
    its own, and multiplied into the picture of those before it (inks multiply, as in
    :func:`tspbot.sim.render.render_traces`), so a job draws each pen once per picture.
    """

    #: Longer side of the stipple and tour pictures, and of the live preview, in pixels (a finished
    #: run shows its full-size pictures).
    STAGE_PX, PREVIEW_PX = 640, 800

    def __init__(self, job: Job, live_dir: Path, t0: float):
        self.job, self.live, self.t0 = job, live_dir, t0
        self.first_preview_s: float | None = None
        self.full_preview_s: float | None = None
        self._version = 0
        self._ink: dict[str, np.ndarray] = {}  # per picture: the light the pens left, (H, W, 3)
        self._inked: dict[str, int] = {}  # per picture: how many pens are in it

    def channels(self, sep: Any) -> None:
        from tspbot.sim.stages import channel_tiles

        self._write("channels", channel_tiles(sep.channels, sep.pens, max_px=self.STAGE_PX // 2))

    def stipples(self, pens: list[Any], points_px: list[np.ndarray], size_px: tuple[int, int],
                 total: int) -> None:
        """Stipples per pen in image pixels on an image of ``size_px`` (W, H); dots a quarter of
        the mean spacing of all ``total`` points (so they keep their size as pens are added)."""
        from tspbot.drawing import Pen
        from tspbot.sim.render import render_traces

        w, h = size_px
        ppu = min(1.0, self.STAGE_PX / max(w, h))
        dot = max(1.5 / ppu, 0.25 * float(np.sqrt(w * h / max(total, 1))))
        self._layered("stipples", len(points_px), lambda k: render_traces(
            [(Pen(pens[k].name, pens[k].color, dot), [q[None] for q in points_px[k]])],
            float(w), float(h), px_per_mm=ppu))

    def tours(self, pens: list[Any], tours_mm: list[np.ndarray], canvas: Any) -> None:
        from tspbot.drawing import Pen
        from tspbot.sim.render import render_traces

        w, h = float(canvas[0]), float(canvas[1])
        ppm = self.STAGE_PX / max(w, h)
        self._layered("tours", len(tours_mm), lambda k: render_traces(
            [(Pen(pens[k].name, pens[k].color, max(0.8 / ppm, 0.05)), [np.asarray(tours_mm[k])])],
            w, h, px_per_mm=ppm))

    def preview(self, layers: list[Any], canvas: Any, *, complete: bool) -> None:
        """The drawing so far, each layer as :func:`~tspbot.sim.render_drawing` draws it."""
        from tspbot.drawing import Drawing
        from tspbot.sim.render import render_drawing

        w, h = float(canvas[0]), float(canvas[1])
        ppm = self.PREVIEW_PX / max(w, h)
        self._layered("preview", len(layers), lambda k: render_drawing(
            Drawing(w, h, [layers[k]]), px_per_mm=ppm))
        now = time.perf_counter() - self.t0
        if self.first_preview_s is None:
            self.first_preview_s = now
        if complete and self.full_preview_s is None:
            self.full_preview_s = now

    def _layered(self, kind: str, n: int, render_one: Callable[[int], np.ndarray]) -> None:
        """Multiply pens ``inked .. n - 1`` (each ``render_one(k)``, alone on white paper) into
        the picture of ``kind`` and write it."""
        done = self._inked.get(kind, 0)
        if done > n:  # never happens within one job; start again rather than show stale pens
            self._ink.pop(kind, None)
            done = 0
        for k in range(done, n):
            light = render_one(k).astype(np.float32) / 255.0
            self._ink[kind] = light if kind not in self._ink else self._ink[kind] * light
        self._inked[kind] = n
        if kind in self._ink:
            self._write(kind, np.clip(np.rint(self._ink[kind] * 255.0), 0, 255).astype(np.uint8))

    def _write(self, kind: str, image: np.ndarray) -> None:
        from tspbot.sim.render import write_png

        self._version += 1
        write_png(image, self.live / f"{kind}.png")
        self.job.emit("picture", stage=kind, image=f"live/{kind}.png?v={self._version}")
