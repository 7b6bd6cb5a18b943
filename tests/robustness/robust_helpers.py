"""Helpers of the robustness suite: small image files, CLI helpers and output-hygiene checks."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
from click.testing import CliRunner, Result

from tspbot.cli import main

#: Files `tspbot art` may leave in its output directory (the stage cache is meant to survive).
ART_OUTPUTS = ("art.svg", "preview.png", "drawing.json", "drawing.npz", "report.json", "palette.toml")


def png_chunk(tag: bytes, body: bytes) -> bytes:
    """One PNG chunk (length, tag, body, CRC)."""
    return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)


def png_bytes(a: np.ndarray) -> bytes:
    """Encode an (H, W, 3|4) uint8/uint16 array as a PNG without Pillow (16-bit RGB(A) included)."""
    h, w, ch = a.shape
    depth = 16 if a.dtype == np.uint16 else 8
    ctype = {3: 2, 4: 6}[ch]
    raw = a.astype(">u2" if depth == 16 else np.uint8).tobytes()
    stride = w * ch * depth // 8
    rows = b"".join(b"\x00" + raw[r * stride:(r + 1) * stride] for r in range(h))
    ihdr = struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", zlib.compress(rows))
            + png_chunk(b"IEND", b""))


def bomb_png(width: int, height: int) -> bytes:
    """A tiny PNG whose header claims ``width x height`` pixels (a decompression bomb)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr)
            + png_chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + png_chunk(b"IEND", b""))


def sample_image(h: int = 20, w: int = 24, seed: int = 0) -> np.ndarray:
    """A small colourful uint8 test image (gradients plus noise)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    a = np.zeros((h, w, 3))
    a[..., 0] = xx / max(1, w - 1)
    a[..., 1] = yy / max(1, h - 1)
    a[..., 2] = 0.5
    a = np.clip(a + 0.1 * rng.standard_normal(a.shape), 0, 1)
    return (a * 255).astype(np.uint8)


def invoke(args: list[str], **kw) -> Result:
    """Run the CLI in-process; exceptions are left to the CLI's own handler."""
    return CliRunner().invoke(main, [str(a) for a in args], **kw)


def assert_clean_error(r: Result, *words: str, code: int = 2) -> str:
    """The run failed with ``code`` and printed one ``error: ...`` line naming ``words``; no traceback."""
    out = r.output
    assert r.exit_code == code, f"exit code {r.exit_code}, output:\n{out}\nexception: {r.exception!r}"
    assert "Traceback" not in out, out
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    lines = [ln for ln in out.strip().splitlines() if ln.strip()]
    err = [ln for ln in lines if ln.startswith(("error:", "Error:", "internal error:"))]
    assert len(err) == 1, f"expected exactly one error line, got:\n{out}"
    for w in words:
        assert w.lower() in err[0].lower(), f"{w!r} not in the error line {err[0]!r}"
    return err[0]


def leftovers(directory: Path) -> list[str]:
    """Outputs and temporaries left under ``directory`` (the stage cache excepted)."""
    if not directory.exists():
        return []
    found = []
    for p in directory.rglob("*"):
        rel = p.relative_to(directory)
        if rel.parts and rel.parts[0] == ".cache" and not p.name.endswith(".part"):
            continue
        if p.is_file() and (p.name in ART_OUTPUTS or p.name.endswith(".part") or ".part" in str(rel)):
            found.append(str(rel))
    return sorted(found)


def part_files(root: Path) -> list[str]:
    """Every temporary (``*.part``) file or folder under ``root``."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if ".part" in p.name)
