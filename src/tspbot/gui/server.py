"""The web app of ``tspbot gui``: a Starlette application over :mod:`tspbot.gui.jobs`.

Endpoints (JSON unless said otherwise)::

    GET  /                                  the page (static/index.html)
    GET  /api/config                        presets, cells, G-code profiles, limits, defaults
    POST /api/images?name=N                 raw image bytes -> {image, width, height, name}
    POST /api/images/{image}/kmeans         {k} -> the pens k-means suggests for the image
    POST /api/palette                       {pens} -> palette TOML (a download)
    GET  /api/runs                          every run (also those of earlier servers)
    POST /api/runs                          {image | parent, name, options, pens} -> {run, job}
    GET  /api/runs/{run}                    one run
    GET  /api/runs/{run}/files/{path}       a file of the run (?download=1: as an attachment)
    GET  /api/runs/{run}/zip                everything the run wrote, as a zip
    GET  /api/runs/{run}/zip/{folder}       one folder of the plan (rosbag2_plan: the ROS 2 bag,
                                            ros2_goals, trajectories, programs), as a zip that
                                            unzips to that folder (``ros2 bag play rosbag2_plan``)
    POST /api/runs/{run}/plan               {cell | cell_toml, speed} -> {job}
    POST /api/runs/{run}/gcode              {profile} -> {files}
    GET  /api/jobs/{job}                    the job's state
    GET  /api/jobs/{job}/events             server-sent events: stage lines, pictures, the end
    POST /api/jobs/{job}/cancel             cancel at the next stage boundary

Requests from other sites are refused (an ``Origin`` that is not this server's, a ``Host`` that is
not the bound one: no page on the web can drive a local server through the browser), and every
file a request names is resolved and checked to lie inside its run folder.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import re
import time
from pathlib import Path
from typing import Any

from sse_starlette.sse import EventSourceResponse
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, PlainTextResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Receive, Scope, Send

from tspbot import fsutil
from tspbot.errors import InputError, ParameterError, TspBotError
from tspbot.gui.jobs import (
    DEFAULT_MAX_UPLOAD_BYTES,
    ArtProgress,
    Job,
    JobQueue,
    Run,
    RunStore,
    check_upload,
    error_line,
    mib,
    palette_toml_from_pens,
)
from tspbot.names import slug
from tspbot.progress import Rates

__all__ = ["Settings", "create_app", "host_name"]

_IMAGE_TOKEN = re.compile(r"^[0-9a-f]{24}\.(png|jpg|tif|bmp|gif|webp)$")
_CSP_PAGE = ("default-src 'self'; img-src 'self' blob: data:; style-src 'self'; script-src 'self'; "
             "connect-src 'self'; frame-src 'self'; object-src 'none'; base-uri 'none'; "
             "form-action 'none'; frame-ancestors 'self'")
# files a run wrote (report.html, animation.html, SVG) run in a sandbox: no access to this app
_CSP_RUN_FILE = "sandbox allow-scripts; frame-ancestors 'self'"


class Settings:
    """What the app is allowed to do: where runs live and the upload limits."""

    def __init__(self, runs_dir: str | Path, *, max_upload_bytes: int = DEFAULT_MAX_UPLOAD_BYTES,
                 max_pixels: int | None = None, allowed_hosts: list[str] | None = None,
                 warm_up: bool = False):
        from tspbot.imageio import DEFAULT_MAX_PIXELS

        self.runs_dir = Path(runs_dir)
        self.max_upload_bytes = int(max_upload_bytes)
        self.max_pixels = int(max_pixels if max_pixels is not None else DEFAULT_MAX_PIXELS)
        self.allowed_hosts = allowed_hosts or ["127.0.0.1", "localhost", "::1", "testserver"]
        self.warm_up = warm_up


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _user_error(exc: BaseException) -> JSONResponse:
    return _error(400, error_line(exc))


def host_name(header: str) -> str | None:
    """The host of a ``Host`` header without its port: ``[::1]:8765`` -> ``::1``,
    ``localhost:80`` -> ``localhost``; ``None`` when the header is malformed."""
    h = header.strip().lower()
    if h.startswith("["):  # an IPv6 address
        end = h.find("]")
        name, rest = (h[1:end], h[end + 1:]) if end > 0 else ("", "")
        port_ok = rest == "" or re.fullmatch(r":\d{1,5}", rest) is not None
    else:
        name, _, port = h.partition(":")
        port_ok = port == "" or port.isdigit()
    return name if name and port_ok else None


class _SameOrigin:
    """Refuse cross-site requests (CSRF on a local server) and requests for another host (DNS
    rebinding: a page on the web resolving its own name to 127.0.0.1), and set the security
    headers."""

    def __init__(self, app: ASGIApp, allowed_hosts: list[str]):
        self.app = app
        self.hosts = None if "*" in allowed_hosts else {h.lower().strip("[]") for h in allowed_hosts}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        origin, host = headers.get("origin"), headers.get("host", "")
        if self.hosts is not None and host_name(host) not in self.hosts:
            resp = PlainTextResponse("Invalid host header", status_code=400)
            await resp(scope, receive, send)
            return
        if origin is not None and origin != "null" and re.sub(r"^https?://", "", origin) != host:
            resp = PlainTextResponse("cross-site requests are refused", status_code=403)
            await resp(scope, receive, send)
            return
        if origin == "null" and scope["method"] != "GET":  # a sandboxed page of a run
            resp = PlainTextResponse("requests from sandboxed pages are refused", status_code=403)
            await resp(scope, receive, send)
            return

        async def send_with_headers(message: Any) -> None:
            if message["type"] == "http.response.start":
                hs = list(message.get("headers", []))
                names = {k.lower() for k, _ in hs}
                if b"content-security-policy" not in names:
                    hs.append((b"content-security-policy", _CSP_PAGE.encode()))
                hs.append((b"x-content-type-options", b"nosniff"))
                hs.append((b"referrer-policy", b"no-referrer"))
                message["headers"] = hs
            await send(message)

        await self.app(scope, receive, send_with_headers)


#: Folders of a plan that download on their own, as zips that unzip to the folder.
PLAN_FOLDERS = {"rosbag2_plan": "ROS 2 bag", "ros2_goals": "FollowJointTrajectory goals",
                "trajectories": "trajectory CSVs", "programs": "robot programs"}

#: The reachability picture of each preset cell, computed once per process (seconds of CPU).
_REACH_PNG: dict[str, bytes] = {}

#: Largest JSON request (a cell file travels in one).
MAX_JSON_BYTES = 2 * 2**20


async def _read_json(request: Request) -> dict[str, Any]:
    """The request's JSON object, refused beyond :data:`MAX_JSON_BYTES`."""
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_JSON_BYTES:
            raise ParameterError(f"the request is larger than {mib(MAX_JSON_BYTES)}")
        chunks.append(chunk)
    return _json_body(b"".join(chunks))


def _json_body(raw: bytes) -> dict[str, Any]:
    try:
        body = json.loads(raw or b"{}")
    except ValueError:
        raise ParameterError("the request is not JSON") from None
    if not isinstance(body, dict):
        raise ParameterError("the request must be a JSON object")
    return body


def art_options(raw: dict[str, Any], palette_path: Path | None) -> tuple[Any, dict[str, Any]]:
    """:class:`~tspbot.pipeline.ArtOptions` from the page's fields, checked; and the fields kept.

    Palettes are ``cmyk``, a preset, ``kmeans:K`` or ``custom`` (the page's pens, written by the
    caller to ``palette_path``): never a path from the request.
    """
    from tspbot.colour.palette import preset_names
    from tspbot.pipeline import ArtOptions
    from tspbot.units import parse_length, parse_size

    allowed = {"palette", "points", "stippler", "canvas", "seed", "d_eps", "kappa_eps", "tsp_time"}
    unknown = set(raw) - allowed
    if unknown:
        raise ParameterError(f"unknown option(s) {', '.join(sorted(unknown))}")
    kept: dict[str, Any] = {}
    palette = raw.get("palette", "cmyk")
    if not isinstance(palette, str):
        raise ParameterError("palette must be text")
    if palette == "custom":
        if palette_path is None:
            raise ParameterError("the custom palette has no pens")
        pal = str(palette_path)
    elif (palette == "cmyk" or palette in preset_names()
          or (re.fullmatch(r"kmeans:\d{1,2}", palette) and 2 <= int(palette[7:]) <= 16)):
        pal = palette
    else:
        raise ParameterError(f"unknown palette {palette[:40]!r}; choose a preset, kmeans:K "
                             "(K 2-16) or edit your pens")
    kept["palette"] = palette
    points = raw.get("points", "auto")
    if isinstance(points, str) and points.strip().lower() == "auto":
        points = "auto"
    elif isinstance(points, str):
        try:
            points = int(points.replace(",", "").replace("_", "").strip())
        except ValueError:
            raise ParameterError(f"points {points[:20]!r} is neither a whole number nor "
                                 "auto") from None
    kept["points"] = points
    canvas = raw.get("canvas")
    canvas_mm = None
    if canvas not in (None, "", "auto"):
        if not isinstance(canvas, str):
            raise ParameterError("canvas must be a size such as 315x250mm or a4")
        canvas_mm = parse_size(canvas)
        kept["canvas"] = canvas
    d_eps = raw.get("d_eps", 0.5)
    if isinstance(d_eps, str):
        d_eps = parse_length(d_eps)
    kept["d_eps"] = d_eps
    kept["kappa_eps"] = raw.get("kappa_eps", 2.0)
    kept["stippler"] = raw.get("stippler", "lbg")
    kept["seed"] = raw.get("seed", 0)
    tsp_time = raw.get("tsp_time")
    kept["tsp_time"] = None if tsp_time in (None, "") else tsp_time
    opts = ArtOptions(palette=pal, points=points, stippler=kept["stippler"], canvas_mm=canvas_mm,
                      seed=kept["seed"], tsp_time=kept["tsp_time"], d_eps=d_eps,
                      kappa_eps=kept["kappa_eps"])
    opts.check()
    return opts, kept


def create_app(settings: Settings) -> Starlette:
    """The app; its job queue starts with it and stops when the app shuts down."""
    store = RunStore(settings.runs_dir)
    uploads = store.root / ".uploads"
    jobs = JobQueue()
    rates = Rates()
    run_jobs: dict[str, str] = {}  # run id -> its latest job

    # --- the jobs ------------------------------------------------------------------------------
    def stop_warm_up() -> None:
        # a real job needs the queue now: what the warm-up loaded stays loaded, the rest loads
        # in the job itself
        for j in jobs.active():
            if j.kind == "warm-up":
                jobs.cancel(j.id)

    def submit_art(run: Run, opts: Any) -> Job:
        stop_warm_up()

        def work(job: Job) -> dict[str, Any]:
            from tspbot.pipeline import ART_OUTPUTS, art, write_art

            run.update(state="running", error=None, job=job.id)
            art_dir, live = run.folder / "art", run.folder / "live"
            live.mkdir(exist_ok=True)
            hint = opts.points if isinstance(opts.points, int) else None
            progress = ArtProgress(job, live, rates, hint)
            fsutil.claim_output(art_dir, "art", legacy=ART_OUTPUTS, outputs=ART_OUTPUTS)
            t0 = time.perf_counter()
            result = art(run.folder / run.meta["image"], opts, cache_dir=art_dir / ".cache",
                         progress=progress, on_stage=progress.on_stage)
            job.check()  # cancelled after the last stage: nothing is written
            t_art = time.perf_counter() - t0
            job.emit("stage", stage="write", message="writing the outputs",
                     elapsed_s=round(time.perf_counter() - progress.t0, 2),
                     fraction=round(max(progress.fraction, 0.97), 3),
                     remaining_s=round(rates.finish_s, 1), next=None, next_s=None)
            t1 = time.perf_counter()
            # the outputs move in at the end of write_art: no cancelling in the middle of it
            write_art(result, art_dir, progress=lambda m: job.emit("log", message=m))
            rates.learn(result.report, time.perf_counter() - t1 + result.report["totals"].get(
                "fidelity_s", 0.0))
            run.update(state="done", error=None, art_s=round(t_art, 2),
                       first_preview_s=_round(progress.first_preview_s),
                       full_preview_s=_round(progress.full_preview_s),
                       total_s=round(time.perf_counter() - progress.t0, 2))
            return run.summary()

        job = jobs.submit(run.id, "art", work, finish=_ended(run, "state", "error"))
        run_jobs[run.id] = job.id
        return job

    def submit_plan(run: Run, cell: str, speed: float) -> Job:
        stop_warm_up()

        def work(job: Job) -> dict[str, Any]:
            from tspbot.pipeline import plan

            run.update(plan_state="running", plan_error=None, plan_job=job.id,
                       plan_cell="cell file" if "/" in cell else cell)
            stages = ("place", "motion", "validate", "simulate", "wrote")
            t0 = time.perf_counter()

            def say(msg: str) -> None:
                word = msg.split(maxsplit=1)[0] if msg.strip() else ""
                if word != "wrote":  # "wrote" comes once the outputs are in: too late to cancel
                    job.check()
                k = stages.index(word) + 1 if word in stages else None
                job.emit("stage" if k else "log", stage=word if k else None, message=msg.rstrip(),
                         elapsed_s=round(time.perf_counter() - t0, 2),
                         fraction=round(k / len(stages), 3) if k else None)

            plan(run.folder / "art", cell, run.folder / "plan", speed_scale=speed, progress=say)
            run.update(plan_state="done", plan_error=None,
                       plan_s=round(time.perf_counter() - t0, 2))
            return run.summary()

        job = jobs.submit(run.id, "plan", work, finish=_ended(run, "plan_state", "plan_error"))
        run_jobs[run.id + "/plan"] = job.id
        return job

    def _ended(run: Run, state_key: str, error_key: str) -> Any:
        """Records a cancelled or failed job in ``run.json`` (a finished one records itself)."""
        def finish(job: Job) -> None:
            if job.state in ("cancelled", "failed"):
                run.update(**{state_key: job.state, error_key: job.error})
        return finish

    # --- endpoints -----------------------------------------------------------------------------
    async def index(request: Request) -> Response:
        return FileResponse(Path(__file__).parent / "static" / "index.html",
                            headers={"cache-control": "no-store"})

    config_cache: list[dict[str, Any]] = []

    async def config(request: Request) -> Response:
        def build() -> dict[str, Any]:
            import numpy as np

            from tspbot.cell import list_presets
            from tspbot.colour import separate
            from tspbot.colour.palette import load_palette, preset_names
            from tspbot.export.gcode import list_profiles
            from tspbot.pipeline import MAX_POINTS

            def pens(ps: Any) -> list[dict[str, Any]]:
                return [{"name": p.name, "color": p.color, "width_mm": p.width_mm} for p in ps]

            # cmyk is computed, not a file: its pens are those of any separation
            presets = {"cmyk": pens(separate(np.full((2, 2, 3), 0.5), "cmyk").pens)}
            for name in preset_names():
                presets[name] = pens(load_palette(name).pens)
            return {"palettes": presets, "cells": list_presets(), "gcode_profiles": list_profiles(),
                    "limits": {"max_upload_bytes": settings.max_upload_bytes,
                               "max_pixels": settings.max_pixels, "max_points": MAX_POINTS},
                    "defaults": {"points": 20000, "stippler": "lbg", "d_eps": 0.5,
                                 "kappa_eps": 2.0, "seed": 0}}

        if not config_cache:  # the same for the server's whole life
            config_cache.append(await run_in_threadpool(build))
        return JSONResponse(config_cache[0])

    async def upload(request: Request) -> Response:
        limit = settings.max_upload_bytes
        declared = request.headers.get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            return _error(413, f"error: the file is {mib(int(declared))}, above the upload limit "
                               f"of {mib(limit)}; choose a smaller image")
        chunks, size = [], 0
        async for chunk in request.stream():
            size += len(chunk)
            if size > limit:
                return _error(413, f"error: the file is above the upload limit of {mib(limit)}; "
                                   "choose a smaller image")
            chunks.append(chunk)
        data = b"".join(chunks)
        try:
            suffix, w, h = await run_in_threadpool(check_upload, data, max_bytes=limit,
                                                   max_pixels=settings.max_pixels)
        except TspBotError as exc:
            return _user_error(exc)
        token = hashlib.sha256(data).hexdigest()[:24] + suffix
        path = uploads / token
        if not path.is_file():
            await run_in_threadpool(fsutil.write_bytes, path, data)
        name = request.query_params.get("name", "image")[:200]
        return JSONResponse({"image": token, "width": w, "height": h, "name": name,
                             "bytes": len(data)})

    def _upload_path(token: Any) -> Path:
        if not isinstance(token, str) or not _IMAGE_TOKEN.match(token):
            raise InputError("unknown image; drop the image again")
        p = uploads / token
        if not p.is_file():
            raise InputError("unknown image (the server lost it); drop the image again")
        return p

    async def kmeans(request: Request) -> Response:
        try:
            body = await _read_json(request)
            path = _upload_path(request.path_params["image"])
            k = body.get("k", 6)
            if isinstance(k, bool) or not isinstance(k, int) or not 2 <= k <= 16:
                raise ParameterError(f"K must be a whole number from 2 to 16, got {k!r}")
            seed = body.get("seed", 0)
            if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
                raise ParameterError(f"--seed must be a whole number from 0 to 2**63 - 1, got "
                                     f"{seed!r}")

            def suggest() -> list[dict[str, Any]]:
                from tspbot.colour import separate
                from tspbot.imageio import downscale_to, load_image

                rgb = downscale_to(load_image(path, max_pixels=settings.max_pixels), 120_000)
                sep = separate(rgb, f"kmeans:{k}", rng=seed)
                return [{"name": p.name, "color": p.color, "width_mm": p.width_mm}
                        for p in sep.pens]

            return JSONResponse({"pens": await run_in_threadpool(suggest)})
        except (TspBotError, OSError, MemoryError) as exc:
            return _user_error(exc)

    async def palette(request: Request) -> Response:
        try:
            body = await _read_json(request)
            text = palette_toml_from_pens(body.get("pens"))
        except TspBotError as exc:
            return _user_error(exc)
        return Response(text, media_type="application/toml",
                        headers={"content-disposition": 'attachment; filename="palette.toml"'})

    def _summary(run: Run) -> dict[str, Any]:
        s = run.summary()
        for key, jkey in (("job", run.id), ("plan_job", run.id + "/plan")):
            jid = run_jobs.get(jkey)
            if jid is not None:
                s[key] = jobs.get(jid).snapshot()
        return s

    async def runs(request: Request) -> Response:
        return JSONResponse({"runs": [_summary(r) for r in store.list()]})

    def _run(request: Request) -> Run:
        return store.get(request.path_params["run"])

    async def run_info(request: Request) -> Response:
        try:
            return JSONResponse(_summary(_run(request)))
        except KeyError:
            return _error(404, "no such run")

    async def new_run(request: Request) -> Response:
        try:
            body = await _read_json(request)
            parent = None
            if body.get("parent") is not None:
                try:
                    parent = store.get(body["parent"])
                except KeyError:
                    raise InputError("the run to start from no longer exists") from None
            if body.get("image") is not None:
                src = _upload_path(body["image"])
                name = str(body.get("name") or "image")
                if parent is not None and (parent.folder / parent.meta["image"]).read_bytes() \
                        != src.read_bytes():
                    parent = None  # another image: no stage of the parent applies
            elif parent is not None:
                src = parent.folder / parent.meta["image"]
                name = parent.meta.get("name", "image")
            else:
                raise InputError("no image: drop or choose an image first")
            raw = body.get("options") or {}
            if not isinstance(raw, dict):
                raise ParameterError("options must be an object")
            toml = (palette_toml_from_pens(body.get("pens")) if raw.get("palette") == "custom"
                    else None)
            # checked before the run folder exists: a refused option leaves nothing behind
            art_options(raw, Path("palette.toml") if toml is not None else None)
            data = await run_in_threadpool(src.read_bytes)
            run = await run_in_threadpool(lambda: store.create(
                data, name, src.suffix, {}, parent=parent, palette_toml=toml))
            opts, kept = art_options(raw, run.folder / "palette.toml" if toml is not None else None)
            run.update(options=kept, **({"pens": body.get("pens")} if toml is not None else {}))
        except (TspBotError, OSError) as exc:
            return _user_error(exc)
        job = submit_art(run, opts)
        return JSONResponse({"run": _summary(run), "job": job.snapshot()})

    async def run_file(request: Request) -> Response:
        try:
            run = _run(request)
            path = store.file(run, request.path_params["path"])
        except KeyError:
            return _error(404, "no such file")
        headers = {"content-security-policy": _CSP_RUN_FILE, "cache-control": "no-cache"}
        if request.query_params.get("download"):
            return FileResponse(path, filename=f"{run.id}-{path.name}", headers=headers,
                                content_disposition_type="attachment")
        return FileResponse(path, headers=headers)

    async def cell_reach(request: Request) -> Response:
        """The reachability map of a preset cell with its largest drawable canvas, before planning."""
        from tspbot.cell import list_presets

        name = request.path_params["cell"]
        if name not in list_presets():  # a preset name only: nothing from the request reaches a path
            return _error(404, "no such cell preset")

        def build() -> bytes:
            from tspbot.cell import largest_canvas, load_cell, reachability_map
            from tspbot.sim.figures import png_bytes, reach_figure

            cell = load_cell(name)
            reach = reachability_map(cell)
            rect = largest_canvas(reach, margin_mm=cell.canvas.margin_mm)
            return png_bytes(reach_figure(reach, cell, canvas=rect,
                                          title=f"{name}: what the arms reach, and the largest canvas"))

        if name not in _REACH_PNG:
            _REACH_PNG[name] = await run_in_threadpool(build)
        return Response(_REACH_PNG[name], media_type="image/png",
                        headers={"cache-control": "max-age=3600"})

    async def run_zip(request: Request) -> Response:
        try:
            run = _run(request)
        except KeyError:
            return _error(404, "no such run")
        part = request.path_params.get("part")
        if part is None:
            data, name = await run_in_threadpool(store.zip_bytes, run), f"{run.id}.zip"
        else:
            if part not in PLAN_FOLDERS:  # a fixed name: nothing from the request reaches a path
                return _error(404, "no such folder")
            try:
                data = await run_in_threadpool(store.zip_bytes, run, f"plan/{part}")
            except KeyError:
                return _error(404, f"this run has no {PLAN_FOLDERS[part]} yet; plan it first")
            name = f"{run.id}-{part}.zip"
        return Response(data, media_type="application/zip",
                        headers={"content-disposition": f'attachment; filename="{name}"'})

    async def run_plan(request: Request) -> Response:
        from tspbot.cell import list_presets, parse_cell

        try:
            run = _run(request)
        except KeyError:
            return _error(404, "no such run")
        try:
            body = await _read_json(request)
            if not (run.folder / "art" / "report.json").is_file():
                raise InputError("this run has no drawing yet; let the art job finish first")
            speed = body.get("speed", 0.2)
            if isinstance(speed, bool) or not isinstance(speed, (int, float)):
                raise ParameterError("speed must be a number")
            if body.get("cell_toml"):
                text = body["cell_toml"]
                if not isinstance(text, str) or len(text) > 1_000_000:
                    raise InputError("the cell file must be TOML text of at most 1 MB")
                parse_cell(text, source="the cell file")  # refused before it is stored
                cell_path = run.folder / "cell.toml"
                fsutil.write_text(cell_path, text)
                cell = str(cell_path)
            else:
                cell = body.get("cell", "dual-ur5e")
                if cell not in list_presets():
                    raise ParameterError(f"unknown cell {str(cell)[:40]!r}; presets: "
                                         f"{', '.join(list_presets())}, or upload a cell file")
        except (TspBotError, OSError) as exc:
            return _user_error(exc)
        job = submit_plan(run, cell, float(speed))
        return JSONResponse({"job": job.snapshot()})

    async def run_gcode(request: Request) -> Response:
        from tspbot.drawing import Drawing
        from tspbot.export.gcode import list_profiles, load_profile, write_gcode
        from tspbot.export.plotter import pen_lengths, plotter_job
        from tspbot.units import parse_size

        try:
            run = _run(request)
        except KeyError:
            return _error(404, "no such run")
        try:
            body = await _read_json(request)
            profile = body.get("profile", "generic-z")
            if profile not in list_profiles():
                raise ParameterError(f"unknown G-code profile {str(profile)[:40]!r}; profiles: "
                                     f"{', '.join(list_profiles())}")
            paper = body.get("paper")
            paper_mm = None if paper in (None, "") else parse_size(str(paper)[:40])
            fit = body.get("fit", False)
            pen_m = body.get("pen_length_m")
            if not isinstance(fit, bool) or (pen_m is not None and (
                    isinstance(pen_m, bool) or not isinstance(pen_m, (int, float)) or not pen_m > 0)):
                raise ParameterError("fit must be true or false, and pen_length_m a positive number "
                                     "of metres")
            art_dir = run.folder / "art"
            out = run.folder / f"gcode-{slug(profile, 'profile')}"

            def write() -> tuple[list[str], dict[str, Any]]:
                prof = load_profile(profile)
                drawing = Drawing.load(art_dir)
                job = plotter_job(drawing, paper_mm=paper_mm, fit=fit, profile=prof)
                lengths = pen_lengths(job.page, None if pen_m is None else float(pen_m))
                with fsutil.output_dir(out, "gcode", protect=(art_dir,)) as tmp:
                    written = write_gcode(job.page, tmp, profile=prof, max_length_m=lengths,
                                          index_extra=job.options)
                index = json.loads((out / written[-1].name).read_text(encoding="utf-8"))
                return [f"{out.name}/{p.name}" for p in written], index["estimate"]

            files, est = await run_in_threadpool(write)
        except (TspBotError, OSError) as exc:
            return _user_error(exc)
        return JSONResponse({"files": files, "estimate": est})

    def _job(request: Request) -> Job:
        return jobs.get(request.path_params["job"])

    async def job_info(request: Request) -> Response:
        try:
            return JSONResponse(_job(request).snapshot())
        except KeyError:
            return _error(404, "no such job")

    async def job_cancel(request: Request) -> Response:
        try:
            job = jobs.cancel(request.path_params["job"])
        except KeyError:
            return _error(404, "no such job")
        return JSONResponse(job.snapshot())

    async def job_events(request: Request) -> Response:
        try:
            job = _job(request)
        except KeyError:
            return _error(404, "no such job")
        last = request.headers.get("last-event-id", "")
        since = int(last) + 1 if last.isdigit() else 0

        async def stream() -> Any:
            nonlocal since
            while True:
                # the job's last event is "end" (its state changes a moment before it is emitted)
                ended = bool(job.events) and job.events[-1]["type"] == "end"
                events = job.events[since:]
                for ev in events:
                    yield {"id": str(ev["seq"]), "event": ev["type"], "data": json.dumps(ev)}
                since += len(events)
                if ended and since >= len(job.events):
                    return
                if await request.is_disconnected():
                    return
                await asyncio.sleep(0.1)

        return EventSourceResponse(stream(), ping=10)

    routes = [
        Route("/", index),
        Route("/api/config", config),
        Route("/api/images", upload, methods=["POST"]),
        Route("/api/images/{image}/kmeans", kmeans, methods=["POST"]),
        Route("/api/palette", palette, methods=["POST"]),
        Route("/api/runs", runs),
        Route("/api/runs", new_run, methods=["POST"]),
        Route("/api/runs/{run}", run_info),
        Route("/api/runs/{run}/files/{path:path}", run_file),
        Route("/api/runs/{run}/zip", run_zip),
        Route("/api/runs/{run}/zip/{part}", run_zip),
        Route("/api/cells/{cell}/reach.png", cell_reach),
        Route("/api/runs/{run}/plan", run_plan, methods=["POST"]),
        Route("/api/runs/{run}/gcode", run_gcode, methods=["POST"]),
        Route("/api/jobs/{job}", job_info),
        Route("/api/jobs/{job}/events", job_events),
        Route("/api/jobs/{job}/cancel", job_cancel, methods=["POST"]),
        Mount("/static", StaticFiles(directory=Path(__file__).parent / "static")),
    ]

    async def lifespan(app: Starlette) -> Any:
        if settings.warm_up:
            jobs.submit("-", "warm-up", _warm_up)
        yield
        jobs.close()

    app = Starlette(routes=routes, lifespan=_asynccm(lifespan),
                    middleware=[Middleware(_SameOrigin, allowed_hosts=settings.allowed_hosts)])
    app.state.store, app.state.jobs = store, jobs
    return app


def _round(v: float | None) -> float | None:
    return None if v is None else round(v, 2)


def _asynccm(fn: Any) -> Any:
    import contextlib

    return contextlib.asynccontextmanager(fn)


def _warm_up(job: Job) -> None:
    """Load the stages' compiled kernels and the picture libraries once, on a tiny drawing with its
    stage pictures, so the first run starts warm."""
    import tempfile

    import numpy as np

    from tspbot.pipeline import ArtOptions, art

    y, x = np.mgrid[0:48, 0:64]
    img = np.stack([x / 64.0, y / 48.0, np.full_like(x, 0.5, dtype=float)], axis=-1)
    with tempfile.TemporaryDirectory() as live:
        pictures = ArtProgress(job, Path(live), Rates(), 200)
        art(img, ArtOptions(points=200, tone="legacy"), progress=lambda _m: job.check(),
            on_stage=pictures.on_stage)
