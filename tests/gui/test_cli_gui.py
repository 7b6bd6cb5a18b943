"""`tspbot gui` on the command line: its options, the missing extra, the warning for other hosts."""

from __future__ import annotations

from click.testing import CliRunner

from tspbot import gui as gui_mod
from tspbot.cli import main


def test_help_lists_the_options():
    res = CliRunner().invoke(main, ["gui", "--help"])
    assert res.exit_code == 0
    for opt in ("--port", "--host", "--open / --no-open", "--runs"):
        assert opt in res.output


def test_without_the_extra_it_says_how_to_install_it(monkeypatch):
    real = gui_mod.importlib.util.find_spec
    monkeypatch.setattr(gui_mod.importlib.util, "find_spec",
                        lambda name, *a: None if name == "sse_starlette" else real(name, *a))
    res = CliRunner().invoke(main, ["gui", "--no-open"])
    assert res.exit_code == 2
    assert res.output.strip() == ('error: tspbot gui needs sse_starlette (the gui extra); '
                                  'install it with: pip install "tspbot[gui]"')


def test_localhost_by_default_and_a_warning_for_other_hosts(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(gui_mod, "serve", lambda runs, **kw: calls.append((runs, kw)))
    res = CliRunner().invoke(main, ["gui", "--no-open", "--runs", str(tmp_path)])
    assert res.exit_code == 0
    assert "warning" not in res.output
    assert calls[-1][1]["host"] == "127.0.0.1"
    assert calls[-1][1]["open_browser"] is False
    res = CliRunner().invoke(main, ["gui", "--no-open", "--host", "0.0.0.0", "--port", "9000"])
    assert res.exit_code == 0
    assert res.output.startswith("warning: listening on 0.0.0.0: anyone who can reach this machine "
                                 "on port 9000")
    assert calls[-1][1]["host"] == "0.0.0.0"
    assert calls[-1][1]["port"] == 9000


def _ipv6_loopback() -> bool:
    import socket

    try:
        with socket.socket(socket.AF_INET6) as s:
            s.bind(("::1", 0))
    except OSError:
        return False
    return True


def test_listens_on_the_ipv6_loopback(tmp_path):
    """`tspbot gui --host ::1` serves the app on [::1] only, with no warning; its Host and Origin
    checks take the bracketed form; a second server on the same port gets a one-line error."""
    import json
    import queue
    import socket
    import subprocess
    import sys
    import threading
    import urllib.error
    import urllib.request

    import pytest

    if not _ipv6_loopback():
        pytest.skip("this machine has no IPv6 loopback (::1)")
    from tspbot.gui import listen

    probe = listen("::1", 0)  # a free port, held until the server is about to start
    port = probe.getsockname()[1]
    probe.close()
    proc = subprocess.Popen([sys.executable, "-m", "tspbot.cli", "gui", "--host", "::1", "--port",
                             str(port), "--no-open", "--runs", str(tmp_path / "runs")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stderr], daemon=True)
    reader.start()
    try:
        first = lines.get(timeout=120)  # the server says where it listens once it does
        assert first.startswith(f"tspbot gui on http://[::1]:{port}/ "), first
        base = f"http://[::1]:{port}"
        with urllib.request.urlopen(f"{base}/", timeout=30) as r:
            assert r.status == 200
            assert b'<script src="/static/app.js"' in r.read()
        with urllib.request.urlopen(f"{base}/api/runs", timeout=30) as r:
            assert json.load(r) == {"runs": []}
        # the page's own requests carry Origin http://[::1]:port; another site's are refused
        body = json.dumps({"pens": [{"name": "ink", "color": "#112233"}]}).encode()
        for origin, status in ((base, 200), ("http://evil.example", 403)):
            req = urllib.request.Request(f"{base}/api/palette", data=body, method="POST", headers={
                "content-type": "application/json", "origin": origin})
            try:
                with urllib.request.urlopen(req, timeout=30) as r:
                    got = r.status
            except urllib.error.HTTPError as exc:
                got = exc.code
                exc.close()  # the error holds the response open
            assert got == status, origin
        req = urllib.request.Request(f"{base}/api/runs", headers={"host": "evil.example"})
        with pytest.raises(urllib.error.HTTPError) as bad:  # DNS rebinding: not the bound host
            urllib.request.urlopen(req, timeout=30)
        bad.value.close()
        assert bad.value.code == 400
        with socket.socket() as s:  # IPv6 loopback only, not IPv4
            s.settimeout(5)
            with pytest.raises(ConnectionRefusedError):
                s.connect(("127.0.0.1", port))
        res = CliRunner().invoke(main, ["gui", "--host", "::1", "--port", str(port), "--no-open",
                                        "--runs", str(tmp_path / "runs2")])
        assert res.exit_code == 2
        assert res.output == (f"error: cannot listen on ::1 port {port}: address already in use; "
                              "choose another --port\n")
    finally:
        proc.terminate()
        proc.wait(30)
        reader.join(30)  # the pipe ends with the server; then close it (an open one warns when freed)
        proc.stderr.close()
    assert not any("warning" in x for x in list(lines.queue))


def test_page_urls_and_unusable_hosts():
    import pytest

    from tspbot.errors import InputError
    from tspbot.gui import listen, page_url

    assert page_url("::1", 8765) == "http://[::1]:8765/"
    assert page_url("127.0.0.1", 80) == "http://127.0.0.1:80/"
    assert page_url("0.0.0.0", 80) == "http://127.0.0.1:80/"  # every address: open it locally
    assert page_url("::", 80) == "http://[::1]:80/"
    with pytest.raises(InputError, match=r"^cannot listen on 192\.0\.2\.1 port 8765: "):
        listen("192.0.2.1", 8765)  # TEST-NET-1: an address no machine here has


def test_host_headers_are_read_with_ipv6_brackets():
    from tspbot.gui.server import host_name

    assert host_name("[::1]:8765") == "::1"
    assert host_name("[::1]") == "::1"
    assert host_name("127.0.0.1:8765") == "127.0.0.1"
    assert host_name("LocalHost") == "localhost"
    for bad in ("[::1", "::1", "[::1]x", "host:port", ""):
        assert host_name(bad) is None, bad
