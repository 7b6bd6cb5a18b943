"""``tspbot gui``: a local web app over the same library API as the CLI.

An artist drops an image, chooses the pens and the parameters, and watches the colour channels, the
stipples, the tours and the drawing appear as each stage of :func:`tspbot.pipeline.art` finishes; a
changed parameter reruns only the stages it affects (the stage cache); two runs compare side by
side; the robot step plans the drawing in a work cell (:func:`tspbot.pipeline.plan`) and shows its
reachability map, simulation, 3D viewer and report; every output downloads, singly or as a zip.

Why this stack: **Starlette** (ASGI, maintained by the Encode team, the base FastAPI is built on)
with **sse-starlette** for server-sent events and **uvicorn** as the server. Progress flows one way,
from the server to the page, which is what server-sent events are (plain HTTP, reconnects and
replays by ``Last-Event-ID`` built into every browser's ``EventSource``), so no websocket protocol
is needed; the app is a dozen endpoints, so FastAPI's validation layer (pydantic) would add a large
dependency for little; NiceGUI would put the page's state on the server and its own front-end
bundle in the package. Starlette's ``TestClient`` tests every endpoint without a browser. The page
is plain HTML, CSS and JavaScript shipped in ``static/``, no CDN and no build step: it works
offline.

Install with ``pip install "tspbot[gui]"``; :func:`require` says so when it is missing.
"""

from __future__ import annotations

import errno
import importlib.util
import socket
from pathlib import Path

from tspbot.errors import InputError, TspBotError

__all__ = [
    "DEFAULT_PORT",
    "LOCAL_HOSTS",
    "GuiUnavailable",
    "listen",
    "page_url",
    "require",
    "serve",
]

DEFAULT_PORT = 8765
#: The loopback addresses and name: binding to one of them needs no warning.
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
_NEEDS = ("starlette", "sse_starlette", "uvicorn")


class GuiUnavailable(TspBotError):
    """The optional web stack of ``tspbot gui`` is not installed."""


def require() -> None:
    """Raise :class:`GuiUnavailable`, saying how to install it, when the ``gui`` extra is
    missing."""
    missing = [m for m in _NEEDS if importlib.util.find_spec(m) is None]
    if missing:
        raise GuiUnavailable(f"tspbot gui needs {', '.join(missing)} (the gui extra); install it "
                             "with: pip install \"tspbot[gui]\"")


def listen(host: str, port: int) -> socket.socket:
    """A socket bound to ``host`` (a name, an IPv4 or an IPv6 address such as ``::1``) and
    ``port``, or a one-line :class:`~tspbot.errors.InputError` saying why it cannot be."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as exc:
        raise InputError(f"--host {host}: not an address of this machine "
                         f"({getattr(exc, 'strerror', None) or exc})") from None
    family, kind, proto, _, addr = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(addr)
        sock.listen(128)  # the port is ours from here on
    except OSError as exc:
        sock.close()
        hint = "; choose another --port" if exc.errno == errno.EADDRINUSE else ""
        raise InputError(f"cannot listen on {host} port {port}: "
                         f"{(exc.strerror or str(exc)).lower()}{hint}") from None
    return sock


def page_url(host: str, port: int) -> str:
    """The address of the page for a server bound to ``host`` (IPv6 in brackets)."""
    shown = {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host)
    return f"http://{f'[{shown}]' if ':' in shown else shown}:{port}/"


def serve(runs_dir: str | Path, *, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
          open_browser: bool = True, on_ready: object = None) -> None:
    """Run the app until interrupted (Ctrl-C), with runs kept in ``runs_dir``.

    ``host`` is an address of this machine, IPv4 or IPv6 (``::1`` is the IPv6 loopback); a
    loopback one accepts requests for the loopback names only (no DNS rebinding).
    """
    require()
    import threading
    import webbrowser

    import uvicorn

    from tspbot import _jit
    from tspbot.gui.server import Settings, create_app

    sock = listen(host, port)  # before anything starts: a refused address is a one-line error
    hosts = list(LOCAL_HOSTS) if host in LOCAL_HOSTS else ["*"]
    app = create_app(Settings(runs_dir, allowed_hosts=hosts, warm_up=True))
    url = page_url(host, port)
    config = uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=3)
    server = uvicorn.Server(config)

    def when_up() -> None:
        import time

        while not server.started and not server.should_exit:
            time.sleep(0.05)
        if server.started:
            if callable(on_ready):
                on_ready(url)
            if open_browser:
                webbrowser.open(url)

    threading.Thread(target=when_up, daemon=True).start()
    _jit.start(("tour", "plan"))  # a cold numba cache compiles on the second core meanwhile
    try:
        server.run(sockets=[sock])
    finally:
        _jit.stop()
        sock.close()
