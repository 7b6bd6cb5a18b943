"""The :class:`Drawing`: the hand-off between the art half and the robot half.

A drawing is a canvas size in millimetres and one :class:`Layer` per pen. Each layer holds strokes: a
polyline (the simplified tour) and, once the path stage has run, the cubic Bézier chain the pen should
follow. Canvas coordinates are millimetres, x to the right, y down, origin at the top-left corner of the
canvas (the SVG and image convention).

Saved as ``drawing.json`` (metadata, human-readable) beside ``drawing.npz`` (the float64 arrays), which
round-trips exactly.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.errors import InputError, ParameterError
from tspbot.names import check_name

__all__ = ["FORMAT_VERSION", "MAX_CANVAS_MM", "MAX_PEN_WIDTH_MM", "Drawing", "Layer", "Pen", "Stroke"]

FORMAT_VERSION = 1
_HEX = re.compile(r"^#[0-9a-fA-F]{6}$")
#: Longest canvas side accepted: 100 m (a mural is a few metres; beyond, float mm lose precision).
MAX_CANVAS_MM = 100_000.0
#: Widest pen read from a palette or drawing file (a broad marker is ~15 mm; a mural brush a few cm).
MAX_PEN_WIDTH_MM = 50.0


@dataclass(frozen=True)
class Pen:
    """A physical pen.

    Attributes
    ----------
    name : str
        Unique name within a drawing (``"cyan"``, ``"Stabilo 88/41"``).
    color : str
        Ink colour as ``"#rrggbb"`` (sRGB).
    width_mm : float
        Line width on paper in millimetres.
    """

    name: str
    color: str
    width_mm: float = 0.3

    def __post_init__(self) -> None:
        check_name(self.name, "pen")
        if not isinstance(self.color, str) or not _HEX.match(self.color):
            raise ParameterError(f"pen {self.name!r}: colour {self.color!r} is not of the form #rrggbb")
        object.__setattr__(self, "color", self.color.lower())
        if isinstance(self.width_mm, bool) or not isinstance(self.width_mm, (int, float, np.floating)) \
                or not np.isfinite(self.width_mm) or not self.width_mm > 0:
            raise ParameterError(f"pen {self.name!r}: width must be a positive number of mm, got "
                                 f"{self.width_mm!r}")

    @property
    def rgb(self) -> tuple[float, float, float]:
        """The colour as sRGB floats in [0, 1]."""
        h = self.color.lstrip("#")
        return tuple(int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4))  # type: ignore[return-value]


@dataclass
class Stroke:
    """One continuous pen-down path.

    Attributes
    ----------
    points : ndarray, shape (N, 2)
        Polyline vertices in mm (canvas coordinates).
    beziers : ndarray, shape (M, 4, 2), optional
        Cubic Bézier chain in mm; segment ``i`` ends where segment ``i + 1`` starts. When present it is
        what the pen draws; ``points`` are the vertices it interpolates.
    closed : bool
        Whether the path returns to its first vertex (the closing edge is drawn).
    """

    points: np.ndarray
    beziers: np.ndarray | None = None
    closed: bool = False

    def __post_init__(self) -> None:
        pts = np.ascontiguousarray(self.points, dtype=np.float64)
        if pts.size % 2 or (pts.ndim == 2 and pts.shape[1] != 2) or pts.ndim > 2:
            raise ParameterError(f"stroke points must have shape (N, 2), got {pts.shape}")
        self.points = pts.reshape(-1, 2)
        if not np.isfinite(self.points).all():
            raise ParameterError("stroke points hold NaN or infinite coordinates")
        if self.beziers is not None:
            bz = np.ascontiguousarray(self.beziers, dtype=np.float64)
            if bz.size % 8 or (bz.ndim == 3 and bz.shape[1:] != (4, 2)) or bz.ndim not in (1, 2, 3):
                raise ParameterError(f"stroke Béziers must have shape (M, 4, 2), got {bz.shape}")
            self.beziers = bz.reshape(-1, 4, 2)
            if not np.isfinite(self.beziers).all():
                raise ParameterError("stroke Béziers hold NaN or infinite coordinates")

    def polyline(self, step_mm: float | None = None) -> np.ndarray:
        """The path the pen follows as a polyline in mm, shape (K, 2).

        With Bézier segments and a ``step_mm``, they are sampled at about that arc-length step; otherwise
        the vertices are returned (with the first repeated at the end for a closed stroke).
        """
        if self.beziers is not None and len(self.beziers) and step_mm is not None:
            from tspbot.geometry import sample_chain

            return sample_chain(self.beziers, step_mm)
        if self.beziers is not None and len(self.beziers):
            b = self.beziers
            return np.vstack([b[:, 0], b[-1:, 3]])
        if self.closed and len(self.points) > 1:
            return np.vstack([self.points, self.points[:1]])
        return self.points

    def length_mm(self, step_mm: float = 0.1) -> float:
        """Length of what the pen draws, in mm (Bézier chains sampled at ``step_mm``)."""
        p = self.polyline(step_mm if self.beziers is not None else None)
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0


@dataclass
class Layer:
    """All strokes of one pen."""

    pen: Pen
    strokes: list[Stroke] = field(default_factory=list)

    @property
    def n_points(self) -> int:
        """Number of polyline vertices over all strokes."""
        return int(sum(len(s.points) for s in self.strokes))


@dataclass
class Drawing:
    """A multi-pen drawing on a canvas of ``width_mm`` × ``height_mm``.

    Attributes
    ----------
    width_mm, height_mm : float
        Canvas size in millimetres.
    layers : list of Layer
        One per pen, in drawing order.
    metadata : dict
        Free-form JSON-serialisable information (source image, parameters, ...).
    """

    width_mm: float
    height_mm: float
    layers: list[Layer] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for v, what in ((self.width_mm, "width"), (self.height_mm, "height")):
            if not np.isfinite(v) or not 0 < v <= MAX_CANVAS_MM:
                raise ParameterError(f"canvas {what} must be a positive number of mm up to "
                                     f"{MAX_CANVAS_MM:,.0f} mm, got {v!r}")
        names = [layer.pen.name for layer in self.layers]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ParameterError(f"duplicate pen name(s) in drawing: {', '.join(sorted(dup))}")

    @property
    def size_mm(self) -> tuple[float, float]:
        return (float(self.width_mm), float(self.height_mm))

    def __iter__(self) -> Iterator[Layer]:
        return iter(self.layers)

    def layer(self, pen_name: str) -> Layer:
        """The layer of the pen called ``pen_name``."""
        for layer in self.layers:
            if layer.pen.name == pen_name:
                return layer
        raise KeyError(pen_name)

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of every stroke in mm; the canvas if there are none."""
        pts = [s.polyline() for layer in self.layers for s in layer.strokes if len(s.points)]
        if self.layers and any(s.beziers is not None for layer in self.layers for s in layer.strokes):
            pts += [
                s.beziers.reshape(-1, 2)
                for layer in self.layers
                for s in layer.strokes
                if s.beziers is not None and len(s.beziers)
            ]
        if not pts:
            return (0.0, 0.0, float(self.width_mm), float(self.height_mm))
        allp = np.vstack(pts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    # --- persistence -------------------------------------------------------------------------
    def to_dict(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Split into a JSON-able description and a dict of named float64 arrays."""
        arrays: dict[str, np.ndarray] = {}
        layers = []
        for li, layer in enumerate(self.layers):
            strokes = []
            for si, s in enumerate(layer.strokes):
                key = f"l{li}_s{si}"
                arrays[key + "_points"] = s.points
                entry: dict[str, Any] = {"points": key + "_points", "n_points": len(s.points),
                                         "closed": bool(s.closed)}
                if s.beziers is not None:
                    arrays[key + "_beziers"] = s.beziers
                    entry["beziers"] = key + "_beziers"
                    entry["n_segments"] = len(s.beziers)
                strokes.append(entry)
            layers.append({
                "pen": {"name": layer.pen.name, "color": layer.pen.color,
                        "width_mm": float(layer.pen.width_mm)},
                "strokes": strokes,
            })
        meta = {
            "format": "tspbot-drawing",
            "format_version": FORMAT_VERSION,
            "units": "mm",
            "axes": "x right, y down, origin top-left of the canvas",
            "canvas_mm": [float(self.width_mm), float(self.height_mm)],
            "layers": layers,
            "metadata": self.metadata,
        }
        return meta, arrays

    def save(self, directory: str | Path) -> Path:
        """Write ``drawing.json`` and ``drawing.npz`` into ``directory`` (atomically); return the JSON path."""
        directory = Path(directory)
        meta, arrays = self.to_dict()
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        fsutil.write_bytes(directory / "drawing.npz", buf.getvalue())
        return fsutil.write_json(directory / "drawing.json", meta)

    @classmethod
    def load(cls, path: str | Path) -> Drawing:
        """Load a drawing from its directory or its ``drawing.json``."""
        path = Path(path)
        jpath = path / "drawing.json" if path.is_dir() else path
        npath = jpath.with_suffix(".npz")
        if not jpath.is_file():
            raise InputError(f"no drawing at {path}: expected a directory holding drawing.json "
                             "(run `tspbot art` first)")
        try:
            meta = json.loads(jpath.read_text(encoding="utf-8"))
            arrays = fsutil.read_npz(npath) if npath.is_file() else {}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(f"cannot read drawing {jpath} (and {npath.name}): {exc}; "
                             "rerun `tspbot art` to write it again") from None
        if not isinstance(meta, dict) or meta.get("format") != "tspbot-drawing":
            raise InputError(f"{jpath} is not a tspbot drawing file")
        version = meta.get("format_version", 1)
        if isinstance(version, bool) or not isinstance(version, int) or version < 1:
            raise InputError(f"{jpath}: format_version {version!r} is not a version number")
        if version > FORMAT_VERSION:
            raise InputError(f"{jpath} is format version {version}, newer than this tspbot reads "
                             f"({FORMAT_VERSION}); upgrade tspbot or rerun `tspbot art`")
        try:
            return cls._from_parts(meta, arrays)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            what = f"missing {exc}" if isinstance(exc, KeyError) else str(exc)
            raise InputError(f"drawing {jpath} is damaged or incomplete ({what}); "
                             "rerun `tspbot art` to write it again") from None

    @classmethod
    def _from_parts(cls, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> Drawing:
        """Rebuild from :meth:`to_dict`'s parts, checking every field's type (raises on any defect)."""
        canvas = meta["canvas_mm"]
        if not isinstance(canvas, list) or len(canvas) != 2 or \
                not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in canvas):
            raise ValueError(f"canvas_mm must be two numbers of mm, got {canvas!r}")
        if not isinstance(meta["layers"], list):
            raise ValueError("layers must be a list")
        layers = []
        for ld in meta["layers"]:
            pen_d = ld["pen"]
            if not isinstance(pen_d, dict) or set(pen_d) - {"name", "color", "width_mm"}:
                raise ValueError(f"pen entry {pen_d!r} is not a name, color and width_mm")
            pen = Pen(**pen_d)
            if pen.width_mm > MAX_PEN_WIDTH_MM:
                raise ValueError(f"pen {pen.name!r} is {pen.width_mm:g} mm wide, more than "
                                 f"{MAX_PEN_WIDTH_MM:g} mm")
            strokes = []
            for sd in ld["strokes"]:
                pts = arrays[sd["points"]]
                if int(sd.get("n_points", len(pts))) != len(pts):
                    raise ValueError(f"stroke {sd['points']} holds {len(pts)} points, "
                                     f"drawing.json says {sd['n_points']}")
                bz = arrays[sd["beziers"]] if sd.get("beziers") else None
                strokes.append(Stroke(pts, bz, bool(sd.get("closed", False))))
            layers.append(Layer(pen, strokes))
        metadata = meta.get("metadata", {})
        if not isinstance(metadata, dict):
            raise ValueError("metadata must be a table")
        return cls(float(canvas[0]), float(canvas[1]), layers, dict(metadata))
