"""A real browser for the page tests: Playwright for Python driving Debian's chromium.

Where there is none (no playwright package, no chromium binary, one that cannot start here, or no
WebGL when a test needs it), :func:`launched` skips the test and says why; a test never passes
without having run.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

#: Flags for a headless chromium on these machines (no network, running as root).
BASE_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync"]
#: WebGL by SwiftShader (software), for the 3D viewer.
WEBGL_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def chromium_path() -> str | None:
    """``$TSPBOT_CHROMIUM``, Debian's ``/usr/bin/chromium`` or one on the PATH."""
    for cand in (os.environ.get("TSPBOT_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
                 shutil.which("chromium-browser")):
        if cand and Path(cand).is_file():
            return cand
    return None


@contextlib.contextmanager
def launched(*, webgl: bool = False) -> Iterator[Any]:
    """A started chromium (a Playwright ``Browser``), closed afterwards; skips saying why without."""
    try:
        from playwright.sync_api import Error, sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed (pip install playwright); browser tests skipped")
    exe = chromium_path()
    if exe is None:
        pytest.skip("no chromium binary (apt-get install chromium); browser tests skipped")
    pw = sync_playwright().start()
    try:
        try:
            b = pw.chromium.launch(executable_path=exe, args=BASE_ARGS + (WEBGL_ARGS if webgl else []))
        except Error as exc:
            pytest.skip(f"chromium at {exe} does not start here: {str(exc).splitlines()[0]}")
        try:
            if webgl:
                page = b.new_page()
                has_gl = page.evaluate("!!document.createElement('canvas').getContext('webgl2')")
                page.close()
                if not has_gl:
                    pytest.skip("this chromium has no WebGL (not even SwiftShader); viewer tests skipped")
            yield b
        finally:
            b.close()
    finally:
        pw.stop()
