"""Robot kinematics benchmark: path-wise IK on a drawing path, UR5e and KUKA iiwa 7 R800.

    python benchmarks/bench_robot.py            # 100k poses, 3 timing repeats
    python benchmarks/bench_robot.py --quick    # 20k poses, 3 repeats, smaller baseline subset

Also times ``RobotModel.reachable`` on a 1 cm grid of pen-down poses over the base-height plane
(181 x 181 = 32,761 poses; --quick: 181 x 56 = 10,136).

Path (BENCHMARKS.md, "Robot kinematics"): chained cubic Bezier strokes over a 30 x 25 cm canvas sampled
every 1 mm, pen perpendicular to the canvas. UR5e: table canvas at base height centred 0.45 m in front of
the base. iiwa 7: table canvas 0.42-0.67 m in front of the base, and a wall canvas 0.8 m in front.
Pen 0.20 m along the flange axis, free yaw about the pen.

Ours: ``RobotModel.follow`` (numba compiled beforehand). Baseline, same script: a generic damped
least-squares numerical IK in numpy (geometric Jacobian, each pose warm-started from the previous one,
full 6-D pose, no yaw freedom) on a 2k-pose subset, its time extrapolated linearly to the full count.

Success per pose: position error < 10 um, rotation error < 1e-4 rad and within the joint limits, with the
pose computed by an FK that does not share code with the solver (the packaged official URDF's joint
chain; spot-checked against yourdfpy on the official URDF in ../shared when present). Branch flips:
changes of the branch signature (UR5e: signs of sin q3, sin q5; iiwa: signs of A2, A4, A6) or a joint
step above 0.2 rad between neighbouring poses. Writes ``benchmarks/results/robot.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
from _timing import timed

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parents[1]


def _shared() -> Path | None:
    env = os.environ.get("TSPBOT_SHARED")
    cand = Path(env) if env else REPO.parent / "shared"
    return cand if cand.is_dir() else None


# ------------------------------------------------------------------------------------------ the path


def bezier_strokes(n_poses: int, *, rng: int = 0, width: float = 0.30, height: float = 0.25,
                   step: float = 0.001) -> np.ndarray:
    """Chained cubic Bezier strokes on a ``width x height`` m canvas sampled every ``step`` m: (n, 2)."""
    gen = np.random.default_rng(rng)
    lo, hi = np.zeros(2), np.array([width, height])
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    p = gen.uniform(lo, hi)
    out, total = [], 0
    while total < n_poses:
        c = np.vstack([p, gen.uniform(lo, hi, size=(3, 2))])
        b = (1 - t) ** 3 * c[0] + 3 * (1 - t) ** 2 * t * c[1] + 3 * (1 - t) * t * t * c[2] + t**3 * c[3]
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(b, axis=0), axis=1))]
        s = np.arange(0.0, arc[-1], step)
        out.append(np.c_[np.interp(s, arc, b[:, 0]), np.interp(s, arc, b[:, 1])])
        total += len(s)
        p = c[3]
    return np.concatenate(out)[:n_poses]


def canvas_poses(canvas: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Pen-tip poses (N, 4, 4): tool x = canvas x, tool z = -canvas z (into the surface)."""
    P = np.tile(np.eye(4), (len(xy), 1, 1))
    P[:, :3, :3] = canvas[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    P[:, :3, 3] = canvas[:3, 3] + xy[:, :1] * canvas[:3, 0] + xy[:, 1:2] * canvas[:3, 1]
    return P


def _canvas(origin: tuple[float, float, float], x: tuple[float, float, float],
            z: tuple[float, float, float]) -> np.ndarray:
    C = np.eye(4)
    C[:3, 0], C[:3, 2] = x, z
    C[:3, 1] = np.cross(C[:3, 2], C[:3, 0])
    C[:3, 3] = origin
    return C


CASES = {
    "ur5e-table": ("ur5e", _canvas((-0.15, 0.325, 0.0), (1, 0, 0), (0, 0, 1))),
    "iiwa7-table": ("iiwa7", _canvas((0.67, -0.15, 0.0), (0, 1, 0), (0, 0, 1))),
    "iiwa7-wall": ("iiwa7", _canvas((0.8, -0.15, 0.75), (0, 1, 0), (-1, 0, 0))),
}


# ------------------------------------------------------------------------------------------ checks


def _urdf_fk(model: Any, q: np.ndarray) -> np.ndarray:
    """Pen-tip poses from the URDF joint chain (independent of the DH kernels)."""
    from tspbot.robot._urdf import chain_frames

    _, tip = chain_frames(list(model._chain), q)
    return tip @ model.tcp


def _quality(model: Any, P: np.ndarray, q: np.ndarray, yaw: np.ndarray) -> dict[str, Any]:
    T = _urdf_fk(model, q)
    c, s = np.cos(yaw), np.sin(yaw)
    target = P.copy()
    target[:, :3, 0] = c[:, None] * P[:, :3, 0] + s[:, None] * P[:, :3, 1]
    target[:, :3, 1] = -s[:, None] * P[:, :3, 0] + c[:, None] * P[:, :3, 1]
    pos = np.linalg.norm(T[:, :3, 3] - target[:, :3, 3], axis=1)
    R = np.swapaxes(target[:, :3, :3], 1, 2) @ T[:, :3, :3]
    sk = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    rot = np.arctan2(0.5 * np.linalg.norm(sk, axis=1), (np.trace(R, axis1=1, axis2=2) - 1) / 2)
    within = np.all((q >= model.lower) & (q <= model.upper), axis=1)
    ok = (pos < 1e-5) & (rot < 1e-4) & within & np.all(np.isfinite(q), axis=1)
    if model.name == "ur5e":
        sig = np.stack([np.sign(np.sin(q[:, 2])), np.sign(np.sin(q[:, 4]))], 1)
        sing = np.arcsin(np.minimum(1.0, np.abs(np.sin(q[:, 4]))))
    else:
        sig = np.sign(q[:, [1, 3, 5]])
        sing = np.abs(q[:, 5])
    flips = int(np.sum(np.any(sig[1:] != sig[:-1], axis=1) | (np.abs(np.diff(q, axis=0)).max(axis=1) > 0.2)))
    return {
        "success_rate": float(ok.mean()),
        "max_position_error_m": float(np.nanmax(pos)),
        "max_rotation_error_rad": float(np.nanmax(rot)),
        "within_limits": bool(within.all()),
        "branch_flips": flips,
        "max_joint_step_rad": float(np.abs(np.diff(q, axis=0)).max()),
        "min_singularity_margin_rad": float(np.nanmin(sing)),
        "min_limit_margin_rad": float(np.min(np.minimum(q - model.lower, model.upper - q)[:, : model.dof - 1])),
    }


def _yourdfpy_spot_check(model: Any, q: np.ndarray, n: int = 50) -> float | None:
    shared = _shared()
    try:
        import yourdfpy
    except ImportError:
        return None
    if shared is None:
        return None
    rel = {"ur5e": "ur5e/ur5e.urdf", "iiwa7": "iiwa7/iiwa7.urdf"}[model.name]
    u = yourdfpy.URDF.load(str(shared / "data" / "robots" / rel), load_meshes=False,
                           build_collision_scene_graph=False)
    idx = np.linspace(0, len(q) - 1, n).astype(int)
    T = model.fk_flange(q[idx])
    err = 0.0
    for k, i in enumerate(idx):
        u.update_cfg(q[i])
        err = max(err, float(np.abs(u.get_transform(model.flange_link, model.base_link) - T[k]).max()))
    return err


# ------------------------------------------------------------------------------------------ baseline


def dls_path(model: Any, P: np.ndarray, q0: np.ndarray, *, lam: float = 1e-3, tol: float = 1e-9,
             max_iter: int = 100) -> np.ndarray:
    """Damped least-squares IK along poses, each warm-started from the previous solution (numpy)."""
    from tspbot.robot import _reference

    a, d, al = np.asarray(model.dh_a), np.asarray(model.dh_d), np.asarray(model.dh_alpha)
    Binv = np.linalg.inv(model.base_T_dh)
    tcp_inv = np.linalg.inv(model.tcp)
    out = np.empty((len(P), model.dof))
    q = q0.astype(float).copy()
    for i in range(len(P)):
        target = Binv @ P[i] @ tcp_inv
        for _ in range(max_iter):
            # frames of all joints (DH), geometric Jacobian
            frames = [np.eye(4)]
            for k in range(model.dof):
                frames.append(frames[-1] @ _reference.dh_fk(q[k : k + 1], a[k : k + 1], d[k : k + 1], al[k : k + 1]))
            T = frames[-1]
            e = np.empty(6)
            e[:3] = target[:3, 3] - T[:3, 3]
            e[3:] = 0.5 * sum(np.cross(T[:3, c], target[:3, c]) for c in range(3))
            if np.abs(e).max() < tol:
                break
            J = np.empty((6, model.dof))
            for k in range(model.dof):
                z, o = frames[k][:3, 2], frames[k][:3, 3]
                J[:3, k] = np.cross(z, T[:3, 3] - o)
                J[3:, k] = z
            q = q + J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(6), e)
            q = np.clip(q, model.lower, model.upper)
        out[i] = q
    return out


# ------------------------------------------------------------------------------------------ runner


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20k poses, smaller baseline subset")
    ap.add_argument("--poses", type=int, default=None, help="number of path poses (default 100k)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)

    from tspbot import robot
    from tspbot.fsutil import write_json

    n = args.poses or (20_000 if args.quick else 100_000)
    n_base = 300 if args.quick else 2_000
    xy = bezier_strokes(n, rng=0)
    results: dict[str, Any] = {"n_poses": n, "baseline_subset": n_base, "repeats": args.repeats,
                               "tcp_m": robot.DEFAULT_TCP_M, "cases": {}}
    rows = []
    for case, (name, canvas) in CASES.items():
        model = robot.load(name)
        P = canvas_poses(canvas, xy)
        model.follow(P[:50])  # compile / load the numba cache outside the timing
        res, wall, cpu = timed(lambda m=model, p=P: m.follow(p), args.repeats)
        q_ours = np.asarray(res.q)
        qual = _quality(model, P, q_ours, np.asarray(res.yaw))
        spot = _yourdfpy_spot_check(model, q_ours)
        # baseline: same start configuration, fixed yaw (generic 6-D pose IK)
        sub = P[:n_base]
        q_b, bwall, bcpu = timed(lambda m=model, p=sub, q=q_ours[0]: dls_path(m, p, q), 1)
        bqual = _quality(model, sub, q_b, np.zeros(len(sub)))
        b_cpu_full = bcpu * n / n_base
        b_wall_full = bwall * n / n_base
        results["cases"][case] = {
            "robot": name,
            "ours": {"wall_s": wall, "cpu_s": cpu, "branch": res.branch, **qual,
                     "yourdfpy_flange_max_abs_diff": spot,
                     "solver_stats": {k: v for k, v in res.stats.items() if k not in ("seconds", "cpu_seconds")}},
            "baseline_dls": {"subset_wall_s": bwall, "subset_cpu_s": bcpu, "extrapolated_wall_s": b_wall_full,
                             "extrapolated_cpu_s": b_cpu_full, **bqual},
            "cpu_speedup_vs_baseline": b_cpu_full / cpu if cpu > 0 else None,
        }
        rows.append((case, "follow (ours)", wall, cpu, qual))
        rows.append((case, f"DLS numpy ({n_base} -> {n // 1000}k)", b_wall_full, b_cpu_full, bqual))

    # reachability maps: pen-down poses on a 1 cm grid of the base-height table plane
    xs = np.arange(-0.9, 0.9001, 0.01)
    X, Y = np.meshgrid(xs, xs[:56] if args.quick else xs)
    grid = np.tile(np.diag([1.0, -1.0, -1.0, 1.0]), (X.size, 1, 1))
    grid[:, 0, 3], grid[:, 1, 3] = X.ravel(), Y.ravel()
    results["reachability"] = {}
    for name in ("ur5e", "iiwa7"):
        model = robot.load(name)
        model.reachable(grid[:10])
        r, wall, cpu = timed(lambda m=model: m.reachable(grid), args.repeats)
        results["reachability"][name] = {"poses": len(grid), "wall_s": wall, "cpu_s": cpu,
                                         "reachable_fraction": float(np.mean(r))}

    print(f"robot kinematics, {n} poses of a 1 mm drawing path (median of {args.repeats}; baseline extrapolated)")
    print(f"{'case':<12} {'solver':<26} {'wall s':>8} {'CPU s':>8} {'success':>8} {'flips':>6} "
          f"{'max step':>9} {'pos err m':>10} {'sing rad':>9}")
    for case, solver, wall, cpu, q in rows:
        print(f"{case:<12} {solver:<26} {wall:8.3f} {cpu:8.3f} {q['success_rate']:8.4f} {q['branch_flips']:6d} "
              f"{q['max_joint_step_rad']:9.4f} {q['max_position_error_m']:10.2e} {q['min_singularity_margin_rad']:9.3f}")
    for case, r in results["cases"].items():
        print(f"{case:<12} CPU speed-up vs DLS baseline: {r['cpu_speedup_vs_baseline']:.1f}x; "
              f"yourdfpy spot check: {r['ours']['yourdfpy_flange_max_abs_diff']}")
    for name, r in results["reachability"].items():
        print(f"reachable() {name}: {r['poses']} poses (1 cm table grid) in {r['wall_s']:.4f} s wall, "
              f"{r['cpu_s']:.4f} s CPU; {100 * r['reachable_fraction']:.1f}% reachable")
    out = RESULTS / "robot.json"
    write_json(out, results)
    print(f"wrote {out}")
    return results


if __name__ == "__main__":
    sys.path.insert(0, str(REPO / "src"))
    main()
