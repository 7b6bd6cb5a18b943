"""A minimal reader of the serial chain of a URDF (joint origins and axes), for link frames.

Only what the robot models need: the chain of joints from a base link to a tip link, each with its
fixed origin transform and, for revolute joints, its axis. Written for the two packaged official URDFs;
meshes and inertias are ignored.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class ChainJoint:
    """One joint of a serial chain: ``origin (4, 4)`` parent->joint frame, ``axis (3,)`` (revolute)."""

    name: str
    kind: str  # "revolute" | "continuous" | "fixed"
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) as a (3, 3) rotation matrix."""
    cr, sr = np.cos(r), np.sin(r)
    cp, sp = np.cos(p), np.sin(p)
    cy, sy = np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _floats(text: str | None, default: tuple[float, float, float]) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    return np.array([float(v) for v in text.split()], dtype=float)


def read_chain(path: Path, base: str, tip: str) -> list[ChainJoint]:
    """Joints from link ``base`` to link ``tip`` of the URDF at ``path``, base first."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"cannot read URDF {path}: {exc}") from exc
    by_child: dict[str, ChainJoint] = {}
    for j in root.findall("joint"):
        o = j.find("origin")
        xyz = _floats(o.get("xyz") if o is not None else None, (0.0, 0.0, 0.0))
        rpy = _floats(o.get("rpy") if o is not None else None, (0.0, 0.0, 0.0))
        T = np.eye(4)
        T[:3, :3] = rpy_matrix(*rpy)
        T[:3, 3] = xyz
        ax = j.find("axis")
        axis = _floats(ax.get("xyz") if ax is not None else None, (1.0, 0.0, 0.0))
        cj = ChainJoint(
            name=j.get("name", ""),
            kind=j.get("type", "fixed"),
            parent=j.find("parent").get("link"),  # type: ignore[union-attr]
            child=j.find("child").get("link"),  # type: ignore[union-attr]
            origin=T,
            axis=axis / np.linalg.norm(axis),
        )
        by_child[cj.child] = cj
    chain: list[ChainJoint] = []
    link = tip
    while link != base:
        if link not in by_child:
            raise InputError(f"URDF {path}: no chain from link {base!r} to {tip!r}")
        cj = by_child[link]
        chain.append(cj)
        link = cj.parent
    chain.reverse()
    return chain


def axis_angle(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 4, 4)`` by angles ``q (...)`` (rad) about the unit ``axis (3,)``."""
    q = np.asarray(q, dtype=float)
    c = np.cos(q)[..., None, None]
    s = np.sin(q)[..., None, None]
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    R = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    out = np.zeros((*q.shape, 4, 4))
    out[..., :3, :3] = R
    out[..., 3, 3] = 1.0
    return out


def chain_frames(chain: list[ChainJoint], q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Link frames of a chain for joint values ``q (..., dof)``.

    Returns ``links (..., dof + 1, 4, 4)`` (the base link and the child link of each moving joint) and
    ``tip (..., 4, 4)`` (the chain's last link), all in the base link frame.
    """
    q = np.asarray(q, dtype=float)
    batch = q.shape[:-1]
    T = np.broadcast_to(np.eye(4), (*batch, 4, 4)).copy()
    links = [T.copy()]
    k = 0
    for cj in chain:
        T = T @ cj.origin
        if cj.kind in ("revolute", "continuous"):
            T = T @ axis_angle(cj.axis, q[..., k])
            k += 1
            links.append(T.copy())
    return np.stack(links, axis=-3), T
