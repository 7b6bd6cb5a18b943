"""Replay a motion plan through forward kinematics and see what the pen tip draws.

Each arm's joint trajectory goes through its robot model's FK (pen-tip pose in the URDF base frame), the
base pose in the world (per sample for a mobile base) and the canvas frame. Where the plan says the pen
is down *and* the tip lies within a contact tolerance of the canvas plane, the tip leaves ink: those
stretches, in canvas mm, are the replayed drawing. Comparing them with the planned drawing gives the
largest deviation (mm) and, rendered, the tone/colour fidelity against the input image.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot._threads import map_threads
from tspbot._memory import release_memory
from tspbot.drawing import Drawing, Pen
from tspbot.errors import ParameterError
from tspbot.export import _plan
from tspbot.geometry import stroke_polyline
from tspbot.sim._fidelity import fidelity
from tspbot.sim._geometry import nearest_distance, stack_dense
from tspbot.sim.render import render_traces, resolution

__all__ = [
    "ReplayResult",
    "SimResult",
    "compare",
    "drawing_extent",
    "drawing_frame",
    "fidelity",
    "replay",
    "simulate",
    "tip_in_canvas",
]

_UNKNOWN = "?"
#: Samples per forward-kinematics block of :func:`tip_in_canvas` (about 20 MB of poses).
_FK_BLOCK = 1 << 17


@dataclass
class ReplayResult:
    """What the pen tips drew.

    Attributes
    ----------
    traces : dict of str to list of ndarray (K, 2)
        Per pen name (``"?"`` where the plan does not say which pen), the inked polylines in canvas mm.
    arms : dict of str to dict
        Per arm: ``samples``, ``pen_down_samples``, ``contact_samples``, ``lifted_pen_down_samples`` (pen
        down but the tip off the surface), ``unplanned_contact_samples`` (pen up but touching),
        ``max_abs_z_pen_down_mm`` (tip height over the plane while drawing), ``duration_s``.
    contact_tol_mm : float
        The tolerance used.
    tips : dict of str to ndarray (T, 3)
        Per arm, the pen tip of every sample in canvas mm (:func:`tip_in_canvas`), kept so that the
        plan's later outputs (``drawn.npz``, the 3D viewer) reuse it instead of running FK again.
    """

    traces: dict[str, list[np.ndarray]] = field(default_factory=dict)
    arms: dict[str, dict[str, Any]] = field(default_factory=dict)
    contact_tol_mm: float = 0.5
    tips: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class SimResult:
    """A replay, its rendering and the figures that compare it with the plan."""

    replay: ReplayResult
    image: np.ndarray
    stats: dict[str, Any]


def tip_in_canvas(traj: Any, cell: Any, *, model: Any = None, rows: np.ndarray | None = None,
                  tips: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """Pen-tip positions of a trajectory in the canvas frame, shape (T, 3), mm (z: height over surface);
    with ``rows``, of those samples only (shape (len(rows), 3)).

    FK runs block by block: a mural's millions of samples would need gigabytes of 4 x 4 poses.
    ``tips``: a replay's :attr:`ReplayResult.tips` of the same plan and cell; the arm's entry is used
    as it is (FK is row by row, so it holds the same numbers) when it has one row per sample.
    """
    t, q, _ = _plan.trajectory_arrays(traj)
    known = (tips or {}).get(str(getattr(traj, "arm", "")))
    if known is not None and known.shape == (len(t), 3):
        return known if rows is None else known[np.asarray(rows, np.int64)]
    model = model if model is not None else _plan.arm_model(traj, cell)
    poses, pose_idx = _plan.base_pose_table(traj, cell, len(t))
    c = _plan.canvas_pose(cell)
    r, o = c[:3, :3], c[:3, 3]
    rows = np.arange(len(t)) if rows is None else np.asarray(rows, np.int64)
    out = np.empty((len(rows), 3))
    for b0 in range(0, len(rows), _FK_BLOCK):
        k = rows[b0 : b0 + _FK_BLOCK]
        tip = np.asarray(model.fk(q[k]), dtype=np.float64).reshape(len(k), 4, 4)
        world = (poses[0] if pose_idx is None else poses[pose_idx[k]]) @ tip
        out[b0 : b0 + len(k)] = (world[:, :3, 3] - o) @ r * 1e3
    return out


class _Unplaced:
    """The frame of a drawing that was never placed: drawing mm = canvas mm (plans built in canvas mm)."""

    scale = 1.0

    def to_canvas(self, pts_mm: Any) -> np.ndarray:
        return np.array(pts_mm, dtype=np.float64).reshape(-1, 2)

    to_drawing = to_canvas


def drawing_frame(placement: Any) -> Any:
    """The drawing-to-canvas mapping of ``placement``: an object with ``to_canvas(pts)`` (drawing mm ->
    canvas mm, (N, 2)), its inverse ``to_drawing(pts)`` and ``scale`` (canvas mm per drawing mm).

    ``placement`` is a :class:`tspbot.cell.Placement` (which mirrors the drawing onto the canvas
    so that it reads right from the pen's side; see there), or None: the drawing lies on the canvas as
    it is, at the canvas origin and scale 1.
    """
    if placement is None:
        return _Unplaced()
    if not all(hasattr(placement, a) for a in ("to_canvas", "to_drawing", "scale")):
        raise ParameterError(
            f"placement must be a tspbot.cell.Placement or None, got {type(placement).__name__}"
        )
    s = float(placement.scale)
    if not (np.isfinite(s) and s > 0):
        raise ParameterError(f"placement scale must be positive, got {s!r}")
    return placement


def drawing_extent(frame: Any, width_mm: float, height_mm: float) -> tuple[float, float, float, float]:
    """Canvas x of the drawing's left and right edges and canvas y of its bottom and top edges (mm),
    ``(left, right, bottom, top)`` as matplotlib's ``imshow(extent=...)`` takes them for an image in
    the drawing's frame (left > right where the placement mirrors the drawing in x, top > bottom where
    it mirrors it in y)."""
    c = frame.to_canvas(np.array([[0.0, 0.0], [width_mm, height_mm]]))
    return (float(c[0, 0]), float(c[1, 0]), float(c[1, 1]), float(c[0, 1]))


def _pen_key(p: Any, drawing: Drawing | None) -> str:
    if p is None:
        return _UNKNOWN
    is_index = isinstance(p, (int, np.integer)) and not isinstance(p, bool)
    if drawing is not None and is_index and 0 <= int(p) < len(drawing.layers):
        return drawing.layers[int(p)].pen.name
    return str(getattr(p, "name", p))


def replay(
    plan: Any,
    cell: Any,
    *,
    contact_tol_mm: float = 0.5,
    drawing: Drawing | None = None,
    models: dict[str, Any] | None = None,
) -> ReplayResult:
    """Replay every arm of ``plan`` in ``cell`` and collect the inked polylines.

    Parameters
    ----------
    plan : MotionPlan or ArmTrajectory or sequence of them
        Per arm ``t (T,)`` s, ``q (T, dof)`` rad, ``pen (T,)`` (1 = down), ``segments`` naming the pen.
    cell : Cell
        Robots' base poses and the canvas plane.
    contact_tol_mm : float
        The tip inks only within this distance of the plane (mm).
    drawing : Drawing, optional
        Resolves pens given by layer index to names.
    models : dict, optional
        Robot model per arm name (default: each trajectory's model, or loaded from the cell).

    Returns
    -------
    ReplayResult
    """
    if not (np.isfinite(contact_tol_mm) and contact_tol_mm > 0):
        raise ParameterError(f"contact_tol_mm must be a positive number, got {contact_tol_mm!r}")
    out = ReplayResult(contact_tol_mm=float(contact_tol_mm))
    trajs = list(_plan.arm_trajectories(plan))
    arms = [str(getattr(traj, "arm", f"arm{k}")) for k, traj in enumerate(trajs)]
    # the arms' FK on threads (nogil kernels), the rest in order
    tips = map_threads(lambda k: tip_in_canvas(trajs[k], cell, model=(models or {}).get(arms[k])), range(len(trajs)))
    for traj, arm, p in zip(trajs, arms, tips, strict=True):
        t, _q, pen = _plan.trajectory_arrays(traj)
        out.tips[arm] = p
        touching = np.abs(p[:, 2]) <= contact_tol_mm
        down = pen == 1
        ink = down & touching
        idx, names = _plan.sample_pen_index(traj, len(t))
        keys = [_pen_key(x, drawing) for x in names] + [_UNKNOWN]  # idx -1: the last, no pen
        # a run breaks where ink stops or the pen changes
        brk = np.ones(len(t) + 1, dtype=bool)
        if len(t) > 1:
            brk[1:-1] = ~(ink[1:] & ink[:-1]) | (idx[1:] != idx[:-1])
        starts = np.flatnonzero(brk[:-1] & ink)
        cuts = np.flatnonzero(brk)  # brk[len(t)] is set, so every run has an end
        ends = cuts[np.searchsorted(cuts, starts, side="right")]
        for s, e in zip(starts, ends, strict=True):
            out.traces.setdefault(keys[idx[s]], []).append(p[s:e, :2].copy())
        zd = np.abs(p[down, 2])
        out.arms[arm] = {
            "samples": len(t),
            "pen_down_samples": int(down.sum()),
            "contact_samples": int(ink.sum()),
            "lifted_pen_down_samples": int((down & ~touching).sum()),
            "unplanned_contact_samples": int((~down & touching).sum()),
            "max_abs_z_pen_down_mm": float(zd.max()) if len(zd) else 0.0,
            "duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
        }
    return out


def compare(
    result: ReplayResult,
    drawing: Drawing,
    *,
    placement: Any = None,
    step_mm: float = 0.05,
    tolerance_mm: float = 0.5,
) -> dict[str, Any]:
    """Deviation of the replayed ink from the planned drawing (canvas mm).

    The drawing is first put where the placement put it on the canvas (``placement.to_canvas``, see
    :func:`drawing_frame`; None: the drawing's own coordinates are canvas mm).

    The planned strokes are sampled every ``step_mm`` (so distances are exact to ``step_mm / 2``), the
    replayed polylines every ``4 · step_mm``; per pen, ``max_deviation_mm`` is the largest distance from
    a replayed point to the planned curves of the same pen (to all pens where the pen is unknown) and
    ``max_missing_mm`` the largest distance from a planned point to the replayed ink (ink that was
    planned but not drawn). ``coverage`` is the share of planned samples within ``tolerance_mm`` of ink.
    """
    if not (np.isfinite(step_mm) and step_mm > 0):
        raise ParameterError(f"step_mm must be positive, got {step_mm!r}")
    frame = drawing_frame(placement)
    sc = float(frame.scale)
    layers = {layer.pen.name: layer for layer in drawing.layers}

    def planned(name: str) -> np.ndarray:
        """One pen's planned curves sampled every ``step_mm`` (made when needed: a mural's are big)."""
        if name not in layers:
            return np.empty((0, 2))
        return stack_dense([frame.to_canvas(stroke_polyline(s, step_mm / 4 / sc))
                            for s in layers[name].strokes], step_mm)

    unknown = stack_dense(result.traces.get(_UNKNOWN, []), 4 * step_mm)
    per_pen: dict[str, dict[str, float]] = {}
    devs, max_missing, n_cov, n_all = [], 0.0, 0, 0
    for name in sorted(set(layers) | set(result.traces)):
        # ink of an unknown pen is measured against every pen's curves, and counts for every pen
        ref = (np.vstack([planned(n) for n in layers] or [np.empty((0, 2))]) if name == _UNKNOWN
               else planned(name))
        got = unknown if name == _UNKNOWN else stack_dense(result.traces.get(name, []), 4 * step_mm)
        d = nearest_distance(got, ref)
        devs.append(d)
        entry = {
            "max_deviation_mm": float(d.max()) if len(d) else 0.0,
            "mean_deviation_mm": float(d.mean()) if len(d) else 0.0,
        }
        if name in layers:
            m = nearest_distance(ref, np.vstack([got, unknown]))
            covered = int(np.sum(m <= tolerance_mm))
            entry["max_missing_mm"] = float(m.max()) if len(m) else 0.0
            entry["coverage"] = covered / len(m) if len(m) else 1.0
            max_missing = max(max_missing, entry["max_missing_mm"])
            n_cov += covered
            n_all += len(m)
        per_pen[name] = entry
    alld = np.concatenate(devs) if devs else np.empty(0)
    return {
        "max_deviation_mm": float(alld.max()) if len(alld) else 0.0,
        "p99_deviation_mm": float(np.percentile(alld, 99)) if len(alld) else 0.0,
        "mean_deviation_mm": float(alld.mean()) if len(alld) else 0.0,
        "max_missing_mm": max_missing,
        "coverage": float(n_cov / n_all) if n_all else 1.0,
        "step_mm": float(step_mm),
        "per_pen": per_pen,
    }


def _placement_stats(frame: Any, drawing: Drawing) -> dict[str, Any]:
    """Where the drawing lies on the canvas: its rectangle's smallest corner, the scale, and the
    canvas axis it is mirrored along (drawing x along canvas -x: ``"x"``; drawing y, down, along
    canvas -y: ``"y"``; None: not mirrored)."""
    left, right, bottom, top = drawing_extent(frame, drawing.width_mm, drawing.height_mm)
    mirror = "x" if right < left else "y" if top > bottom else None
    return {"x0_mm": min(left, right), "y0_mm": min(top, bottom), "scale": float(frame.scale),
            "mirror": mirror}


def _default_blur_mm(drawing: Drawing) -> float:
    """Mean spacing of the drawing's vertices, ``sqrt(area / n)`` (mm), at least 1 mm.

    TSP art shows tone only at the scale of its point spacing, so that is the blur at which it is
    compared with its input (as the stippling benchmarks do).
    """
    n = sum(layer.n_points for layer in drawing.layers)
    if n == 0:
        return 1.0
    return max(1.0, float(np.sqrt(drawing.width_mm * drawing.height_mm / n)))


def block_mean(image: np.ndarray, k: int) -> np.ndarray:
    """Mean over k x k pixel blocks (edge rows/columns that do not fill a block are dropped), float."""
    scale = 1.0 / 255.0 if image.dtype == np.uint8 else 1.0
    if k == 1:
        return np.asarray(image, dtype=np.float64) * scale
    h, w = (image.shape[0] // k) * k, (image.shape[1] // k) * k
    out = np.empty((h // k, w // k, *image.shape[2:]), dtype=np.float64)
    rows = max(1, (1 << 22) // max(1, w * k))  # block rows at a time: no float copy of a mural's image
    for r0 in range(0, h // k, rows):
        r1 = min(h // k, r0 + rows)
        band = np.asarray(image[r0 * k : r1 * k, :w], dtype=np.float32)
        means = band.reshape(r1 - r0, k, w // k, k, -1).mean(axis=(1, 3), dtype=np.float64)
        out[r0:r1] = means.reshape(out[r0:r1].shape)
    return out * scale


def simulate(
    plan: Any,
    cell: Any,
    drawing: Drawing,
    *,
    placement: Any = None,
    reference_rgb: np.ndarray | None = None,
    dpi: float | None = None,
    px_per_mm: float | None = None,
    contact_tol_mm: float = 0.5,
    step_mm: float = 0.05,
    blur_mm: float | None = None,
) -> SimResult:
    """Replay, render (``sim.png``) and compare in one call.

    Parameters
    ----------
    plan, cell
        As for :func:`replay`.
    drawing : Drawing
        The planned drawing: pens (colours, widths), canvas size, and the curves to compare with.
    placement : Placement, optional
        Where the drawing lies on the canvas plane (:func:`drawing_frame`). The image is rendered in
        the drawing's frame (the ink mapped back by ``placement.to_drawing``), pixel for pixel like the
        preview, i.e. the canvas as seen from the pen's side, but with each pen's physical width: a
        drawing enlarged by ``scale`` on the canvas shows lines ``scale`` times thinner than the preview.
    reference_rgb : ndarray (H, W, 3), optional
        The input image (float in [0, 1] or uint8) covering the canvas, for tone/colour fidelity.
    dpi, px_per_mm : float, optional
        Rendering resolution (default 150 dpi).
    contact_tol_mm, step_mm
        See :func:`replay` and :func:`compare`.
    blur_mm : float, optional
        Gaussian sigma (mm, drawing frame) of the fidelity comparison; default the mean spacing of the
        drawing's vertices ``sqrt(area / n)``, at least 1 mm.

    Returns
    -------
    SimResult
        ``image`` (H, W, 3) uint8; ``stats`` with the comparison, per-arm figures and, with a reference,
        ``fidelity`` (``psnr_tone``, ``ssim_tone``, ``delta_e_mean``, ``delta_e_p95``).
    """
    res = replay(plan, cell, contact_tol_mm=contact_tol_mm, drawing=drawing)
    release_memory()  # the replay's temporaries, before the render's image (a mural's peak)
    ppm = resolution(dpi, px_per_mm)
    pens = {layer.pen.name: layer.pen for layer in drawing.layers}
    fallback = drawing.layers[0].pen if drawing.layers else Pen("ink", "#000000", 0.3)
    order = [n for n in pens if n in res.traces] + [n for n in res.traces if n not in pens]
    frame = drawing_frame(placement)
    sc = float(frame.scale)
    items = []
    for n in order:
        pen = pens.get(n, Pen(n if n != _UNKNOWN else "unknown", fallback.color, fallback.width_mm))
        # back into drawing mm; a pen's physical width is width_mm on the canvas
        items.append(
            (
                Pen(pen.name, pen.color, pen.width_mm / sc),
                [frame.to_drawing(p) for p in res.traces[n]],
            )
        )
    image = render_traces(items, drawing.width_mm, drawing.height_mm, px_per_mm=ppm)
    del items
    release_memory()  # and the render's, before the comparison's trees
    stats: dict[str, Any] = {
        "deviation": compare(res, drawing, placement=placement, step_mm=step_mm),
        "arms": res.arms,
        "contact_tol_mm": res.contact_tol_mm,
        "placement": _placement_stats(frame, drawing),
    }
    stats["max_deviation_mm"] = stats["deviation"]["max_deviation_mm"]
    if reference_rgb is not None:
        blur = _default_blur_mm(drawing) if blur_mm is None else float(blur_mm)
        if not (np.isfinite(blur) and blur > 0):
            raise ParameterError(f"blur_mm must be a positive number of mm, got {blur_mm!r}")
        # compared blurred, so 2 px per blur sigma suffice: block-average down to that first
        k = max(1, min(int(blur * ppm / 2.0), min(image.shape[:2]) // 64))
        small = block_mean(image, k)
        stats["fidelity"] = fidelity(reference_rgb, small, sigma_px=blur * ppm / k)
        stats["fidelity"]["blur_mm"] = blur
    return SimResult(res, image, stats)
