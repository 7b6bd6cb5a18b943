"""Two arms drawing at once: a schedule in which they never come within the margin, and its interlocks.

:func:`coordinate` takes two arm trajectories planned independently (each from t = 0, as if alone) and
returns them on one clock. Each trajectory is cut into **blocks** at its pen-up rest points (never with
the pen on the paper, never at the end of an approach): a stroke with its approach and lift, a travel, a
tool-change stage. One arm (*first*) keeps its timing; the other (*second*) waits
at the start of a block where needed, so that

- no block of the second arm overlaps in time a block of the first whose swept volume (every capsule
  at every sample, with the motion bound between samples) comes within the safety margin of it, and
- no rest of the second arm overlaps a block of the first that comes within the margin of its pose.

When a rest would collide, the block before it starts later (the arm waits before, not inside, the
other's way). Both choices of the first arm are scheduled and the shorter kept. The result is checked
again by the collision gate, time-resolved.

**Interlocks.** Every block boundary of both arms is a :class:`SyncPoint`: an arm passes it only after
the other arm has passed every boundary that comes before it in the schedule (ties: the first arm's
first). So the boundaries happen in the scheduled order however late either arm runs (an operator at a
pop-up, a slow gripper), blocks overlap only as scheduled, and the swept-volume test above makes every
overlap safe for any timing within it.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tspbot.errors import ValidationError

from .trajectory import ArmTrajectory, Segment, SyncPoint

__all__ = ["CoordinationStats", "coordinate", "rest_blocks"]

_NO_WAIT_BEFORE = ("draw", "lift")  # a boundary before these has the pen on the paper
_NO_WAIT_AFTER = ("draw", "approach")  # ... and after these


@dataclass
class CoordinationStats:
    """What the schedule cost: per arm busy and waiting seconds, the blocks and checks."""

    first: str
    second: str
    makespan_s: float
    busy_s: dict[str, float]
    waiting_s: dict[str, float]
    blocks: dict[str, int]
    waits: int
    pair_checks: int
    seconds: float
    backtracks: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "first": self.first,
            "second": self.second,
            "makespan_min": round(self.makespan_s / 60, 3),
            "busy_min": {a: round(v / 60, 3) for a, v in self.busy_s.items()},
            "waiting_min": {a: round(v / 60, 3) for a, v in self.waiting_s.items()},
            "blocks": self.blocks,
            "waits": self.waits,
            "pair_checks": self.pair_checks,
            "backtracks": self.backtracks,
            "seconds": round(self.seconds, 3),
        }


def rest_blocks(traj: ArmTrajectory) -> list[tuple[float, float, int, int]]:
    """The trajectory cut at every segment boundary where the arm may wait (pen up, at rest).

    Returns ``(t0, t1, i0, i1)`` per block: its time span (s) and first / last sample index.
    """
    segs = traj.segments
    if not segs:
        return [(0.0, traj.duration, 0, len(traj.t) - 1)]
    out = []
    first = segs[0]
    for a, b in itertools.pairwise(segs):
        if a.kind in _NO_WAIT_AFTER or b.kind in _NO_WAIT_BEFORE:
            continue
        out.append((first.t0, a.t1, first.i0, a.i1))
        first = b
    out.append((first.t0, segs[-1].t1, first.i0, segs[-1].i1))
    return [x for x in out if x[3] > x[2]] or [(0.0, traj.duration, 0, len(traj.t) - 1)]


class _Swept:
    """One arm's capsule timeline on a grid, cut into blocks, with per-block boxes for quick rejection."""

    def __init__(self, tl: Any, blocks: list[tuple[float, float]], dt: float) -> None:
        self.tl, self.dt = tl, dt
        n = len(tl.t)
        self.idx = [
            (min(int(np.floor(a / dt + 1e-9)), n - 1), min(int(np.ceil(b / dt - 1e-9)), n - 1))
            for a, b, _i0, _i1 in blocks
        ]
        r = tl.bodies.radius[None, :] + np.maximum(tl.inflation, 0.0)
        live = tl.inflation > -1.0
        lo = np.where(live[..., None], tl.points.min(axis=2) - r[..., None], np.inf).min(axis=1)
        hi = np.where(live[..., None], tl.points.max(axis=2) + r[..., None], -np.inf).max(axis=1)
        self.box = np.array(
            [[lo[i0 : i1 + 1].min(axis=0), hi[i0 : i1 + 1].max(axis=0)] for i0, i1 in self.idx]
        )
        self.pose_box = np.stack([lo, hi], axis=1)

    def pts(self, i0: int, i1: int) -> tuple[np.ndarray, np.ndarray]:
        return (
            np.ascontiguousarray(self.tl.points[i0 : i1 + 1]),
            np.ascontiguousarray(self.tl.inflation[i0 : i1 + 1]),
        )


@dataclass
class _Solo:
    """One arm's trajectory as a plan of its own (its own clock, its own duration)."""

    arm: str
    traj: ArmTrajectory

    @property
    def arms(self) -> dict[str, ArmTrajectory]:
        return {self.arm: self.traj}

    @property
    def duration(self) -> float:
        return self.traj.duration


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    d = np.maximum(0.0, np.maximum(a[0] - b[1], b[0] - a[1]))
    return float(np.sqrt((d * d).sum()))


def coordinate(
    arms: dict[str, ArmTrajectory],
    robots: dict[str, Any],
    model: Any,
    cell: Any,
    *,
    dt: float = 0.01,
) -> tuple[dict[str, ArmTrajectory], CoordinationStats]:
    """Put two independently planned arm trajectories on one clock without collisions; add interlocks.

    Parameters
    ----------
    arms : mapping arm -> ArmTrajectory
        Exactly two, each from its own t = 0, starting and ending at its park pose.
    robots : mapping arm -> RobotModel
    model : tspbot.collision.CollisionModel
    cell : tspbot.cell.Cell
    dt : float
        Grid of the swept volumes (s); the gate checks the result on the same grid.

    Returns
    -------
    arms : dict of ArmTrajectory
        Both on one clock, ending together; the second arm's waits are ``wait`` segments; every block
        boundary of both is a :class:`SyncPoint`.
    stats : CoordinationStats

    Raises
    ------
    ValidationError
        The second arm's work can never be done clear of the first's (e.g. its strokes pass through the
        first arm's park pose).
    """
    from tspbot import collision

    c0 = time.process_time()
    if len(arms) != 2:
        raise ValueError("coordinate() schedules exactly two arms")
    margin = float(model.margin_m)
    sw: dict[str, _Swept] = {}
    blocks = {a: rest_blocks(arms[a]) for a in arms}
    for a, tr in arms.items():
        tl = collision.plan_timelines(_Solo(a, tr), cell, robots, model, dt=dt)[0]
        sw[a] = _Swept(tl, blocks[a], dt)

    def run(first: str, second: str) -> tuple[dict[str, ArmTrajectory], CoordinationStats]:
        X, Y = sw[first], sw[second]
        pairs = np.array(
            [
                (i, j)
                for i in range(len(Y.tl.bodies.capsules))
                for j in range(len(X.tl.bodies.capsules))
            ],
            np.int64,
        )
        rY, rX = Y.tl.bodies.radius, X.tl.bodies.radius
        n_checks = 0
        cache: dict[tuple[int, int], bool] = {}
        rest_cache: dict[tuple[int, int], bool] = {}
        nX = len(X.idx)
        x_end = X.idx[-1][1]  # after it the first arm rests at its last pose ("block" nX)

        def x_span(i: int) -> tuple[int, int]:
            return X.idx[i] if i < nX else (x_end, np.iinfo(np.int64).max // 4)

        def x_pts(i: int) -> tuple[np.ndarray, np.ndarray]:
            return X.pts(*X.idx[i]) if i < nX else X.pts(x_end, x_end)

        def x_box(i: int) -> np.ndarray:
            return X.box[i] if i < nX else X.pose_box[x_end]

        def hits(yp: tuple[np.ndarray, np.ndarray], ybox: np.ndarray, i: int) -> bool:
            nonlocal n_checks
            if _gap(ybox, x_box(i)) >= margin:
                return False
            n_checks += 1
            xp = x_pts(i)
            d = collision._kernels.sets_min(yp[0], rY, yp[1], xp[0], rX, xp[1], pairs, margin)[0]
            return bool(d < margin)

        def block_hits(j: int, i: int) -> bool:
            key = (j, i)
            if key not in cache:
                cache[key] = hits(Y.pts(*Y.idx[j]), Y.box[j], i)
            return cache[key]

        def rest_hits(j: int, i: int) -> bool:
            key = (j, i)
            if key not in rest_cache:
                k = Y.idx[j][0]
                rest_cache[key] = hits(Y.pts(k, k), Y.pose_box[k], i)
            return rest_cache[key]

        x_starts = np.array([x_span(i)[0] for i in range(nX + 1)])

        def overlapping(u: int, v: int) -> range:
            """First-arm blocks whose span meets [u, v] (grid indices)."""
            lo = max(int(np.searchsorted(x_starts, u, side="right")) - 1, 0)
            hi = int(np.searchsorted(x_starts, v, side="right"))
            return range(lo, min(hi, nX + 1))

        # Schedule the second arm: block j is shifted by sig[j] whole grid steps (non-decreasing); a rise
        # of the shift is a wait at the block's first pose.
        nY = len(Y.idx)
        n_back = 0  # rests that could not be kept clear: the block before them started later
        sig: list[int] = []
        earliest = [0] * nY
        j = 0
        guard = 0
        while j < nY:
            guard += 1
            if guard > 200 * (nY + nX) + 1000:
                raise ValidationError(
                    f"arm {second} cannot be scheduled clear of arm {first} (no progress)"
                )
            i0, i1 = Y.idx[j]
            s_prev = sig[j - 1] if j else 0
            arrive = Y.idx[j - 1][1] + s_prev if j else 0  # grid index where the arm comes to this rest
            s_j = max(s_prev, earliest[j])
            backtrack = False
            while True:
                if s_j > s_prev:
                    u, v = arrive, i0 + s_j
                    bad_rest = [
                        i
                        for i in overlapping(u, v)
                        if x_span(i)[1] > u and x_span(i)[0] < v and rest_hits(j, i)
                    ]
                else:
                    bad_rest = []
                if bad_rest:
                    need = max(x_span(i)[1] for i in bad_rest)
                    n_back += 1
                    if j == 0 or need >= np.iinfo(np.int64).max // 8:
                        i = bad_rest[0]
                        raise ValidationError(
                            f"arm {second} cannot wait clear of arm {first} before its block {j} (from "
                            f"t = {blocks[second][j][0]:.1f} s of its own plan): its pose there is within the "
                            f"safety margin of arm {first}'s motion from t = {x_span(i)[0] * dt:.1f} s; "
                            "nothing was exported — move the park poses or docks, or use --mode shared"
                        )
                    earliest[j - 1] = max(earliest[j - 1], need - Y.idx[j - 1][1])
                    sig.pop()
                    j -= 1
                    backtrack = True
                    break
                bad = [i for i in overlapping(i0 + s_j, i1 + s_j) if block_hits(j, i)]
                if not bad:
                    break
                if nX in bad:  # in the way of where the first arm ends up: it never leaves
                    raise ValidationError(
                        f"arm {second}'s block {j} (from t = {blocks[second][j][0]:.1f} s of its own "
                        f"plan) comes within the safety margin of arm {first}'s final pose; nothing "
                        "was exported — move the park poses or docks, or use --mode shared"
                    )
                s_j = max(x_span(i)[1] for i in bad) - i0
            if backtrack:
                continue
            sig.append(s_j)
            j += 1
        out, stats = _assemble(arms, first, second, blocks, sig, dt, n_checks, c0)
        stats.backtracks = n_back
        return out, stats

    # Either arm may go first: keep the shorter schedule (the longer job first is the usual winner).
    order = sorted(arms, key=lambda a: (-arms[a].duration, list(arms).index(a)))
    results, errors = [], []
    for first, second in (order, order[::-1]):
        try:
            results.append(run(first, second))
        except ValidationError as exc:
            errors.append(exc)
    if not results:
        raise errors[0]
    out, stats = min(results, key=lambda r: r[1].makespan_s)
    stats.seconds = time.process_time() - c0
    return out, stats


def _assemble(
    arms: dict[str, ArmTrajectory],
    first: str,
    second: str,
    blocks: dict[str, list],
    sig: list[int],
    dt: float,
    n_checks: int,
    c0: float,
) -> tuple[dict[str, ArmTrajectory], CoordinationStats]:
    """Shift the second arm's blocks to their starts, add the waits, end both together, add syncs."""
    tr = arms[second]
    bl = blocks[second]
    seg_i0 = np.array([x.i0 for x in tr.segments])
    # whole grid steps, so that the shifted samples are the ones checked against the first arm's grid
    start = [a + sig[j] * dt for j, (a, _b, _i0, _i1) in enumerate(bl)]
    t_parts: list[np.ndarray] = []
    q_parts: list[np.ndarray] = []
    qd_parts: list[np.ndarray] = []
    segs: list[Segment] = []
    n = 0  # samples so far
    arrive: list[float] = []
    waits = 0
    for j, (a, _b, k0, k1) in enumerate(bl):
        off = start[j] - a
        if j == 0:
            t_parts.append(tr.t[k0 : k1 + 1] + off)
            q_parts.append(tr.q[k0 : k1 + 1])
            qd_parts.append(tr.qd[k0 : k1 + 1])
            base = 0
        else:
            prev_end = start[j - 1] + (bl[j - 1][1] - bl[j - 1][0])
            arrive.append(prev_end)
            if sig[j] > sig[j - 1]:  # wait here: one more sample, the same pose, at rest
                region = tr.segments[min(int(np.searchsorted(seg_i0, k0)), len(seg_i0) - 1)].region
                segs.append(Segment("wait", prev_end, start[j], 0, -1, n - 1, n, None, region))
                t_parts.append(np.array([start[j]]))
                q_parts.append(tr.q[k0 : k0 + 1])
                qd_parts.append(np.zeros((1, tr.q.shape[1])))
                n += 1
                waits += 1
            base = n - 1  # sample k0 is the one just appended (or the previous block's last)
            t_parts.append(tr.t[k0 + 1 : k1 + 1] + off)
            q_parts.append(tr.q[k0 + 1 : k1 + 1])
            qd_parts.append(tr.qd[k0 + 1 : k1 + 1])
        n = base + (k1 - k0) + 1
        # the block's segments: they are contiguous and sorted, and the block's ends are segment ends
        for x in tr.segments[int(np.searchsorted(seg_i0, k0)) : int(np.searchsorted(seg_i0, k1))]:
            segs.append(
                replace(x, t0=x.t0 + off, t1=x.t1 + off, i0=base + x.i0 - k0, i1=base + x.i1 - k0)
            )

    def move(t: float) -> float:
        for j, (a, b, _k0, _k1) in enumerate(bl):
            if t < b - 1e-9 or j == len(bl) - 1:
                return t + start[j] - a
        return t

    out = dict(arms)
    t_new = np.concatenate(t_parts)
    out[second] = replace(
        tr,
        t=t_new,
        q=np.concatenate(q_parts),
        qd=np.concatenate(qd_parts),
        segments=segs,
        gripper=[replace(g, t=move(g.t)) for g in tr.gripper],
        events=[replace(e, t0=move(e.t0), t1=move(e.t0) + (e.t1 - e.t0)) for e in tr.events],
        pen=_pen_flags(segs, len(t_new)),
        base_pose_index=np.zeros(len(t_new), np.int32),
        syncs=[],
    )
    T = max(x.duration for x in out.values())
    for a, x in list(out.items()):
        if x.duration < T - 1e-9:
            out[a] = _hold_to(x, T)  # the one that finishes first holds its park pose
    # interlocks at every block boundary, in schedule order (ties: the first arm's first)
    departures = [start[j] for j in range(1, len(bl)) if sig[j] > sig[j - 1]]
    times = {
        first: [b for _a, b, _i, _k in blocks[first][:-1]],
        second: sorted(arrive + departures),
    }  # exact sample times (a departure follows a wait)
    order = sorted([(t, 0, first) for t in times[first]] + [(t, 1, second) for t in times[second]])
    count = {first: 0, second: 0}
    syncs: dict[str, list[SyncPoint]] = {first: [], second: []}
    for t, _rank, a in order:
        other = second if a == first else first
        count[a] += 1
        i = min(int(np.searchsorted(out[a].t, t - 1e-9)), len(out[a].t) - 1)
        syncs[a].append(SyncPoint(float(t), i, count[a], other, count[other], "schedule order"))
    for a in out:
        out[a] = replace(out[a], syncs=syncs[a])
    busy = {
        a: float(sum(x.duration for x in out[a].segments if x.kind not in ("wait", "park")))
        for a in out
    }
    waiting = {a: float(sum(x.duration for x in out[a].segments if x.kind == "wait")) for a in out}
    stats = CoordinationStats(
        first,
        second,
        T,
        busy,
        waiting,
        {a: len(blocks[a]) for a in blocks},
        waits,
        n_checks,
        time.process_time() - c0,
    )
    return out, stats


def _pen_flags(segs: list[Segment], n: int) -> np.ndarray:
    pen = np.zeros(n, np.int8)
    for s in segs:
        if s.pen:
            pen[s.i0 : s.i1 + 1] = 1
    return pen


def _hold_to(tr: ArmTrajectory, T: float) -> ArmTrajectory:
    i0 = len(tr.t) - 1
    region = tr.segments[-1].region if tr.segments else 0
    seg = Segment("park", tr.duration, T, 0, -1, i0, i0 + 1, None, region)
    bpi = (
        None
        if tr.base_pose_index is None
        else np.append(tr.base_pose_index, tr.base_pose_index[-1])
    )
    return replace(
        tr,
        t=np.append(tr.t, T),
        q=np.vstack([tr.q, tr.q[-1:]]),
        qd=np.vstack([tr.qd, 0 * tr.qd[-1:]]),
        pen=np.append(tr.pen, 0).astype(np.int8),
        segments=[*tr.segments, seg],
        base_pose_index=bpi,
    )
