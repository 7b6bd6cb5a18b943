"""Robot models (UR5e, KUKA LBR iiwa 7 R800) built from the packaged official parameters."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .._threads import for_row_blocks
from ..errors import InputError, ParameterError
from ..geometry import inv_pose, rot_z
from . import _kin
from ._follow import FollowResult, follow
from ._urdf import ChainJoint, chain_frames, read_chain

__all__ = ["DEFAULT_TCP_M", "ROBOT_NAMES", "FollowResult", "RobotModel", "load"]

ROBOT_NAMES = ("ur5e", "iiwa7")
_TWO_PI = 2.0 * np.pi
_IDENTITY = np.eye(4)
DEFAULT_TCP_M = 0.20  # flange -> pen tip along the flange axis (3-finger gripper holding a pen)
_ALIASES = {"ur5e": "ur5e", "ur5": "ur5e", "iiwa7": "iiwa7", "iiwa": "iiwa7", "lbr_iiwa_7_r800": "iiwa7"}


def _data_dir() -> Path:
    return Path(str(resources.files("tspbot") / "data" / "robots"))


@cache
def _params() -> dict[str, Any]:
    path = _data_dir() / "robots.toml"
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:  # pragma: no cover - broken installation
        raise InputError(f"robot parameter file {path} is missing: reinstall tspbot") from exc


@cache
def _chain(urdf: str, base: str, tip: str) -> tuple[ChainJoint, ...]:
    return tuple(read_chain(_data_dir() / urdf, base, tip))


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RobotModel:
    """Kinematic model of one arm with a pen tool; metres and radians throughout.

    Build it with :func:`load`. Poses are (4, 4) homogeneous transforms of the pen tip in the URDF base
    frame (UR5e: ``base_link``; iiwa: ``lbr_link_0``), tool z along the pen towards its tip.

    Attributes
    ----------
    name : str
        ``"ur5e"`` or ``"iiwa7"``.
    dof : int
        Number of joints (6 or 7).
    joint_names : tuple of str
        URDF joint names.
    lower, upper : ndarray, shape (dof,)
        Position limits (rad).
    vmax : ndarray, shape (dof,)
        Velocity limits (rad/s).
    amax : ndarray, shape (dof,)
        Acceleration limits (rad/s^2): UR5e 5, iiwa 10 by default (the vendors' motion-planning configs).
    tcp : ndarray, shape (4, 4)
        Flange (URDF ``tool0`` / ``lbr_link_ee``) -> pen tip transform.
    base_link, flange_link : str
        URDF names of the base frame and the flange frame.
    link_names : tuple of str
        URDF links whose frames :meth:`fk_links` returns (base link first).
    singularity_margin : float
        Hard minimum (rad) kept from singular configurations by :meth:`follow` and :meth:`reachable`
        (UR5e: wrist q5 from 0 and pi, elbow q3 from 0; iiwa: A2 and A6 from 0).
    limit_comfort, singularity_comfort : float
        iiwa arm-angle choice: bands (rad) near joint limits / A2, A6 = 0 inside which the elbow is
        turned away; outside them the elbow angle is left unchanged.
    """

    name: str
    title: str
    dof: int
    joint_names: tuple[str, ...]
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    vmax: np.ndarray = field(repr=False)
    amax: np.ndarray = field(repr=False)
    tcp: np.ndarray = field(repr=False)
    base_link: str
    flange_link: str
    link_names: tuple[str, ...]
    source: str = field(repr=False)
    licence: str = field(repr=False)
    urdf_path: Path = field(repr=False)
    singularity_margin: float = 0.05
    limit_comfort: float = 0.35
    singularity_comfort: float = 0.35
    dh_a: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    dh_d: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    dh_alpha: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    base_T_dh: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    _chain: tuple[ChainJoint, ...] = field(repr=False, default=())

    # ------------------------------------------------------------------ frames
    @property
    def controller_base_T_base_link(self) -> np.ndarray:
        """(4, 4) pose of the URDF base frame in the robot controller's base frame.

        UR5e: the controller's ``base`` is ``base_link`` turned 180 degrees about z, so a pose ``T`` in
        ``base_link`` is ``controller_base_T_base_link @ T`` in URScript / ur_rtde. iiwa: identity.
        """
        return inv_pose(self.base_T_dh)

    @property
    def tcp_is_axial(self) -> bool:
        """True when the tool z axis is the flange axis (needed for the free pen yaw)."""
        return bool(np.allclose(self.tcp[:3, 2], (0.0, 0.0, 1.0), atol=1e-12)
                    and np.allclose(self.tcp[:2, 3], 0.0, atol=1e-12))

    # ------------------------------------------------------------------ forward kinematics
    def _check_q(self, q: Any) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim == 0 or q.shape[-1] != self.dof:
            raise ParameterError(f"{self.name}: joint array must have shape (..., {self.dof}), got {q.shape}")
        return q

    def fk_flange(self, q: Any) -> np.ndarray:
        """Flange poses ``(..., 4, 4)`` in the URDF base frame for joint angles ``q (..., dof)`` (rad)."""
        return self._fk_framed(q, _IDENTITY)

    def fk(self, q: Any) -> np.ndarray:
        """Pen-tip poses ``(..., 4, 4)`` in the URDF base frame for joint angles ``q (..., dof)`` (rad)."""
        return self._fk_framed(q, self.tcp)

    def _fk_framed(self, q: Any, post: np.ndarray) -> np.ndarray:
        q = self._check_q(q)
        flat = np.ascontiguousarray(q.reshape(-1, self.dof))
        pre = np.ascontiguousarray(self.base_T_dh, dtype=float)
        post = np.ascontiguousarray(post, dtype=float)
        T = np.empty((len(flat), 4, 4))
        for_row_blocks(lambda lo, hi: _kin.dh_fk_framed_into(flat[lo:hi], self.dh_a, self.dh_d, self.dh_alpha,
                                                             pre, post, T[lo:hi]), len(flat))
        return T.reshape((*q.shape[:-1], 4, 4))

    def fk_links(self, q: Any) -> np.ndarray:
        """URDF link frames ``(..., dof + 1, 4, 4)`` (``link_names``: base link, then one per joint).

        Each frame is the one in which that link's URDF visual/collision geometry is given, in the URDF
        base frame; computed from the packaged official URDF's joint origins and axes.
        """
        q = self._check_q(q)
        links, _ = chain_frames(list(self._chain), q)
        return links

    def margins(self, q: Any) -> dict[str, np.ndarray]:
        """Distances of configurations ``q (..., dof)`` from limits and singular configurations.

        Returns a dict of ``(...)`` arrays: ``limits`` (smallest distance of any joint to its limits),
        ``wrist`` (UR: q5 from 0/pi; iiwa: |A6|), ``elbow`` (UR: q3 from 0; iiwa: |A4|), ``shoulder``
        (iiwa: |A2|; UR: the wrist centre's clearance from the shoulder-axis cylinder, in metres).
        """
        q = self._check_q(q)
        lim = np.minimum(q - self.lower, self.upper - q).min(axis=-1)
        if self.name == "ur5e":
            wrist = np.arcsin(np.clip(np.abs(np.sin(q[..., 4])), 0.0, 1.0))
            elbow = np.arcsin(np.clip(np.abs(np.sin(q[..., 2])), 0.0, 1.0))
            links = self.fk_flange(q)
            dh = inv_pose(self.base_T_dh) @ links
            w = dh[..., :2, 3] - self.dh_d[5] * dh[..., :2, 2]
            shoulder = np.hypot(w[..., 0], w[..., 1]) - self.dh_d[3]
        else:
            wrist = np.abs(q[..., 5])
            elbow = np.abs(q[..., 3])
            shoulder = np.abs(q[..., 1])
        return {"limits": lim, "wrist": wrist, "elbow": elbow, "shoulder": shoulder}

    # ------------------------------------------------------------------ inverse kinematics
    def _flange_targets(self, poses: np.ndarray) -> np.ndarray:
        """Pen-tip poses (URDF base) -> flange poses in DH frame 0, ``(N, 4, 4)``."""
        return np.ascontiguousarray(self._dh_T_base @ poses @ self._tcp_inv)

    @property
    def _dh_T_base(self) -> np.ndarray:
        return inv_pose(self.base_T_dh)

    @property
    def _tcp_inv(self) -> np.ndarray:
        return inv_pose(self.tcp)

    def _check_poses(self, poses: Any, what: str = "poses") -> np.ndarray:
        P = np.asarray(poses, dtype=float)
        if P.ndim < 2 or P.shape[-2:] != (4, 4):
            raise ParameterError(f"{what} must have shape (..., 4, 4), got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise ParameterError(f"{what} contain NaN or infinite values")
        R = P[..., :3, :3]
        err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max() if P.size else 0.0
        if err > 1e-6:
            raise ParameterError(f"{what}: rotation parts are not orthonormal (error {err:.2g}); "
                                 "pass proper homogeneous transforms")
        return P

    def _check_seed(self, seed: Any) -> np.ndarray | None:
        if seed is None:
            return None
        s = np.asarray(seed, dtype=float)
        if s.shape != (self.dof,) or not np.all(np.isfinite(s)):
            raise ParameterError(f"{self.name}: seed must be {self.dof} finite joint angles (rad), got {s.shape}")
        return s

    def ik(self, pose: Any, seed: Any = None, *, free_yaw: bool = False) -> np.ndarray:
        """All IK solutions of one pen-tip pose within the joint limits, nearest to ``seed`` first.

        Parameters
        ----------
        pose : array_like, shape (4, 4)
            Pen-tip pose in the URDF base frame (m).
        seed : array_like, shape (dof,), optional
            Joint angles (rad) the solutions should be near. UR5e: each of the 8 branches is returned
            once, with every +-360 degree joint wrapped to the value nearest to the seed. iiwa: one
            solution per branch (signs of A2, A4, A6) at the seed's arm angle, or (when that one leaves
            the limits, or without a seed) at the arm angle with the largest margins from the limits and
            the A2/A6 singularities. Without a seed the solutions come ordered by margin (best first).
        free_yaw : bool
            Let the pen turn about its own axis: the last joint is then set to ``seed[-1]`` (UR5e: its
            natural value without a seed; iiwa: 0), and the solution reaches ``pose @ Rz(yaw)`` for some
            yaw. Needs a tool whose z axis is the flange axis.

        Returns
        -------
        ndarray, shape (K, dof)
            Joint angles (rad), K between 0 (unreachable) and 8.
        """
        P = self._check_poses(pose, "pose")
        if P.shape != (4, 4):
            raise ParameterError(f"ik takes one (4, 4) pose, got {P.shape}; use follow() for a path")
        s = self._check_seed(seed)
        if free_yaw and not self.tcp_is_axial:
            raise ParameterError("free_yaw needs a tool whose z axis is the flange axis; pass free_yaw=False")
        F = self._flange_targets(P[None])[0]
        sols: list[np.ndarray] = []
        scores: list[float] = []
        if self.name == "ur5e":
            q6_free = 0.0 if s is None else float(s[5])
            Qb, okb = _kin.ur_all_branches(F, q6_free, self.dh_a, self.dh_d, self.dh_alpha, 2)
            Q = Qb[okb]
            if free_yaw and s is not None:
                Q[:, 5] = s[5]
            Q = self._wrap_near(Q, s)
            Q = Q[np.all((Q >= self.lower) & (Q <= self.upper), axis=1)]
            sols.extend(Q)
            scores.extend(-np.minimum(np.abs(np.sin(Q[:, 4])), np.abs(np.sin(Q[:, 2]))))
        else:
            q7 = (float(s[6]) if s is not None else 0.0) if free_yaw else None
            psi_seed = _kin.iiwa_arm_angle(s, self.dh_d) if s is not None else None
            M = np.empty((7, 3, 3))
            q = np.empty(7)
            for br in range(8):
                g2 = 1.0 - 2.0 * ((br >> 2) & 1)
                sign4 = 1.0 - 2.0 * ((br >> 1) & 1)
                g6 = 1.0 - 2.0 * (br & 1)
                ok, q4 = _kin.iiwa_setup_sign(F, self.dh_d, sign4, M)
                if not ok:
                    continue
                cost = np.inf
                if psi_seed is not None and np.isfinite(psi_seed):
                    _kin.iiwa_psi(M, q4, psi_seed, g2, g6, q)
                    cost = _kin.iiwa_cost(q, self.lower, self.upper, self.limit_comfort,
                                          self.singularity_comfort, 0.0, free_yaw)
                if not np.isfinite(cost):
                    psi, cost = _kin.iiwa_best_psi(M, q4, g2, g6, self.lower, self.upper, self.limit_comfort,
                                                   self.singularity_comfort, 0.0, free_yaw, 72)
                    if not np.isfinite(cost):
                        continue
                    _kin.iiwa_psi(M, q4, psi, g2, g6, q)
                qq = q.copy()
                if q7 is not None:
                    qq[6] = q7
                sols.append(qq)
                scores.append(float(cost))
        if not sols:
            return np.empty((0, self.dof))
        Q = np.array(sols)
        key = np.linalg.norm(Q - s, axis=1) if s is not None else np.array(scores)
        Q = Q[np.argsort(key, kind="stable")]
        # exact duplicates happen at singular poses (several branches coincide)
        d = np.abs(Q[:, None, :] - Q[None, :, :]).max(axis=2)
        dup = np.triu(d <= 1e-9, k=1).any(axis=0)
        return Q[~dup]

    def _wrap_near(self, q: np.ndarray, seed: np.ndarray | None) -> np.ndarray:
        """Joints ``q (..., dof)`` moved by multiples of 2 pi towards ``seed`` within the limits."""
        if seed is None:
            return q
        v = q + _TWO_PI * np.round((seed - q) / _TWO_PI)
        # the nearest turn may leave the limits (seed near a limit): step one turn back inside
        v = np.where(v > self.upper, v - _TWO_PI, v)
        v = np.where(v < self.lower, v + _TWO_PI, v)
        return np.where((v >= self.lower) & (v <= self.upper), v, q)

    def reachable(
        self,
        poses: Any,
        *,
        free_yaw: bool = True,
        limit_margin: float = 0.0,
        singularity_margin: float | None = None,
    ) -> np.ndarray:
        """Whether each pen-tip pose ``(N, 4, 4)`` (or ``(..., 4, 4)``) has an IK solution with margins.

        Parameters
        ----------
        poses : array_like, shape (..., 4, 4)
            Pen-tip poses in the URDF base frame (m).
        free_yaw : bool
            The pen may turn about its axis (iiwa: A7 is then not checked).
        limit_margin : float
            Joint-limit margin (rad) every joint must keep (iiwa; the UR5e's +-360 degree joints always
            have a wrapped value far from their limits).
        singularity_margin : float, optional
            Hard singularity margin (rad); default ``self.singularity_margin``.

        Returns
        -------
        ndarray of bool, shape (...)
        """
        P = self._check_poses(poses)
        if limit_margin < 0 or (singularity_margin is not None and singularity_margin < 0):
            raise ParameterError("margins must be >= 0 (rad)")
        sm = self.singularity_margin if singularity_margin is None else float(singularity_margin)
        flat = P.reshape(-1, 4, 4)
        F = self._flange_targets(flat)
        if self.name == "ur5e":
            sin_m = float(np.sin(min(sm, np.pi / 2)))
            out = _kin.ur_reach_batch(F, self.dh_a, self.dh_d, sin_m, sin_m, 0.0)
        else:
            if free_yaw and not self.tcp_is_axial:
                raise ParameterError("free_yaw needs a tool whose z axis is the flange axis; pass free_yaw=False")
            out = _kin.iiwa_reach_batch(F, self.dh_d, self.lower, self.upper, float(limit_margin), sm,
                                        bool(free_yaw), 36)
        return out.reshape(P.shape[:-2])

    def follow(
        self,
        poses: Any,
        q0: Any = None,
        *,
        free_yaw: bool = True,
        max_step: float = 0.25,
    ) -> FollowResult:
        """Continuous path-wise IK along pen-tip poses; see :func:`tspbot.robot._follow.follow`."""
        return follow(self, poses, q0, free_yaw=free_yaw, max_step=max_step)


def load(
    name: str,
    *,
    tcp: float | Any = DEFAULT_TCP_M,
    accel_limits: float | Any = None,
    singularity_margin: float = 0.05,
    limit_comfort: float = 0.35,
    singularity_comfort: float = 0.35,
) -> RobotModel:
    """Load a robot model from the packaged official parameters.

    Parameters
    ----------
    name : {"ur5e", "iiwa7"}
        Robot.
    tcp : float or array_like, shape (4, 4)
        Pen tip: distance (m) along the flange z axis, or a flange -> tool (4, 4) transform. Default
        0.20 m (a 3-finger gripper holding a pen).
    accel_limits : float or array_like, shape (dof,), optional
        Joint acceleration limits (rad/s^2); default UR5e 5, iiwa 10 (the vendors' planning configs;
        neither vendor publishes them).
    singularity_margin : float
        Hard singularity margin (rad) kept by ``follow`` and ``reachable`` (UR5e: q5 from 0/pi and q3
        from 0; iiwa: A2 and A6 from 0).
    limit_comfort, singularity_comfort : float
        iiwa: bands (rad) near the joint limits / the A2, A6 singularities inside which the arm angle is
        turned away from them (outside the bands it is left unchanged, which keeps joint motion minimal).

    Returns
    -------
    RobotModel

    Raises
    ------
    ParameterError
        Unknown robot name or invalid tcp / limits.
    """
    key = _ALIASES.get(str(name).lower())
    if key is None:
        raise ParameterError(f"unknown robot {name!r}: choose one of {', '.join(ROBOT_NAMES)}")
    p = _params()[key]
    dof = len(p["joint_names"])
    if np.ndim(tcp) == 0:
        length = float(tcp)
        if not np.isfinite(length) or not (0.0 <= length <= 1.0):
            raise ParameterError(f"tcp must be a length in [0, 1] m along the flange axis, got {tcp!r}")
        T_tcp = np.eye(4)
        T_tcp[2, 3] = length
    else:
        T_tcp = np.asarray(tcp, dtype=float)
        if T_tcp.shape != (4, 4) or not np.all(np.isfinite(T_tcp)):
            raise ParameterError(f"tcp must be a float (m) or a (4, 4) transform, got shape {T_tcp.shape}")
        R = T_tcp[:3, :3]
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0 or np.any(T_tcp[3] != (0, 0, 0, 1)):
            raise ParameterError("tcp transform must be a rigid (4, 4) homogeneous transform")
    if accel_limits is None:
        amax = np.full(dof, float(p["amax_rad_s2"]))
    else:
        a = np.asarray(accel_limits, dtype=float)
        if a.shape not in ((), (dof,)) or not np.all(np.isfinite(a)) or np.any(a <= 0):
            raise ParameterError(f"accel_limits must be a positive number or {dof} positive values (rad/s^2)")
        amax = np.broadcast_to(a, (dof,)).copy()
    if not (0.0 <= singularity_margin < 0.5):
        raise ParameterError("singularity_margin must be in [0, 0.5) rad")
    if not (0.0 < limit_comfort < 1.5 and 0.0 < singularity_comfort < 1.5):
        raise ParameterError("limit_comfort and singularity_comfort must be in (0, 1.5) rad")
    base_T_dh = rot_z(float(p["dh_base_yaw"]))
    if key == "ur5e":
        link_names = ("base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link",
                      "wrist_2_link", "wrist_3_link")
    else:
        link_names = tuple(f"lbr_link_{i}" for i in range(8))
    chain = _chain(p["urdf"], p["urdf_base"], p["urdf_flange"])
    return RobotModel(
        name=key,
        title=p["title"],
        dof=dof,
        joint_names=tuple(p["joint_names"]),
        lower=_readonly(np.radians(p["lower_deg"])),
        upper=_readonly(np.radians(p["upper_deg"])),
        vmax=_readonly(np.radians(p["vmax_deg_s"])),
        amax=_readonly(amax),
        tcp=_readonly(T_tcp),
        base_link=p["urdf_base"],
        flange_link=p["urdf_flange"],
        link_names=link_names,
        source=p["source"],
        licence=p["licence"],
        urdf_path=_data_dir() / p["urdf"],
        singularity_margin=float(singularity_margin),
        limit_comfort=float(limit_comfort),
        singularity_comfort=float(singularity_comfort),
        dh_a=_readonly(p["dh_a"]),
        dh_d=_readonly(p["dh_d"]),
        dh_alpha=_readonly(p["dh_alpha"]),
        base_T_dh=_readonly(base_T_dh),
        _chain=chain,
    )
