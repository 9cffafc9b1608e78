"""Collision queries of a cell: arm capsules against obstacles and against capsules.

Everything is batched: configurations along the first axes, capsules along
the last, and the SSV distance kernels of :mod:`planner.ssv` run once per
obstacle (or once for all capsule pairs) over the whole batch.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robots import Robot

from . import ssv
from .ssv import Capsule, Rectangle, Sphere

__all__ = ["Obstacles", "pair_distances", "self_collision_pairs", "self_pair_masks"]


class Obstacles:
    """The static obstacles of a cell, as SSV shapes.

    Args:
        shapes: Spheres, capsules and rectangles (world frame, metres).
    """

    def __init__(self, shapes: Sequence[Sphere | Capsule | Rectangle]) -> None:
        """Keep the shapes."""
        self.shapes = tuple(shapes)

    def __len__(self) -> int:
        """Number of obstacles."""
        return len(self.shapes)

    def per_obstacle(self, seg: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """SSV distances of capsules to each obstacle.

        Args:
            seg: Capsule end points, shape (..., K, 2, 3) [m].
            radii: Capsule radii, shape (K,) [m].

        Returns:
            Distances, shape (..., K, n_obstacles) [m].
        """
        a, b = seg[..., 0, :], seg[..., 1, :]
        r = np.broadcast_to(radii, a.shape[:-1])
        out = np.empty(a.shape[:-1] + (len(self.shapes),))
        fa, fb, fr = a.reshape(-1, 3), b.reshape(-1, 3), r.reshape(-1)
        for i, s in enumerate(self.shapes):
            if isinstance(s, Sphere):
                d = ssv.capsule_sphere_batch(fa, fb, fr, s.center, s.radius)
            elif isinstance(s, Capsule):
                d = ssv.capsule_capsule_batch(fa, fb, fr, s.a, s.b, s.radius)
            else:
                d = ssv.capsule_rectangle_batch(
                    fa, fb, fr, s.center, s.rotation, s.half_extents, s.radius
                )
            out[..., i] = np.asarray(d).reshape(a.shape[:-1])
        return out

    def distances(self, seg: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Distance of each capsule to the nearest obstacle, shape (..., K) [m].

        ``inf`` when the cell has no obstacle.
        """
        if not self.shapes:
            return np.full(seg.shape[:-2], np.inf)
        return self.per_obstacle(seg, radii).min(axis=-1)


def pair_distances(
    seg_a: np.ndarray,
    radii_a: np.ndarray,
    seg_b: np.ndarray,
    radii_b: np.ndarray,
    pairs: np.ndarray | None = None,
) -> np.ndarray:
    """SSV distances between capsules of two sets (or of one arm with itself).

    Args:
        seg_a: End points (N, Ka, 2, 3) [m].
        radii_a: Radii (Ka,) [m].
        seg_b: End points (N, Kb, 2, 3) [m].
        radii_b: Radii (Kb,) [m].
        pairs: Index pairs (P, 2) into (a, b); None for all Ka x Kb pairs
            (in row-major order).

    Returns:
        Distances, shape (N, P) [m].
    """
    if pairs is None:
        ka, kb = seg_a.shape[-3], seg_b.shape[-3]
        ii, jj = np.meshgrid(np.arange(ka), np.arange(kb), indexing="ij")
        pairs = np.stack([ii.ravel(), jj.ravel()], axis=1)
    if len(pairs) == 0:
        return np.zeros(seg_a.shape[:-3] + (0,))
    i, j = pairs[:, 0], pairs[:, 1]
    sa, sb = seg_a[..., i, :, :], seg_b[..., j, :, :]
    shape = sa.shape[:-2]
    ra = np.broadcast_to(np.asarray(radii_a)[i], shape).reshape(-1)
    rb = np.broadcast_to(np.asarray(radii_b)[j], shape).reshape(-1)
    d = ssv.capsule_capsule_batch(
        sa[..., 0, :].reshape(-1, 3), sa[..., 1, :].reshape(-1, 3), ra,
        sb[..., 0, :].reshape(-1, 3), sb[..., 1, :].reshape(-1, 3), rb,
    )
    return np.asarray(d).reshape(shape)


_SELF_PAIRS: dict[tuple, np.ndarray] = {}


def self_collision_pairs(robot: Robot, *, samples: int = 400, always: float = 0.95) -> np.ndarray:
    """Capsule pairs of one arm checked for self-collision, shape (P, 2).

    Starts from :attr:`robots.Robot.self_pair_candidates` (no capsules on the
    same or adjacent joints) and drops, like an SRDF's ``Default``/``Never``
    entries made by a setup assistant, the pairs that touch in at least
    ``always`` of ``samples`` random configurations (deterministic seed):
    links that meet by construction, such as those sharing a wrist centre.
    Computed once per arm description.
    """
    key = (str(robot.urdf_path), robot.ee_frame, len(robot.capsules), samples, always)
    hit = _SELF_PAIRS.get(key)
    if hit is not None:
        return hit
    cand = robot.self_pair_candidates
    if len(cand):
        rng = np.random.default_rng(12345)
        qs = rng.uniform(robot.lower, robot.upper, size=(samples, robot.nq))
        seg, radii = robot.capsules_in_world(qs)
        d = pair_distances(seg, radii, seg, radii, cand)
        cand = cand[np.mean(d <= 0.0, axis=0) < always]
    out = np.array(cand, dtype=int).reshape(-1, 2)
    out.setflags(write=False)
    _SELF_PAIRS[key] = out
    return out


_MASKS: dict[tuple, np.ndarray] = {}


def self_pair_masks(robot: Robot, pairs: np.ndarray) -> np.ndarray:
    """Which joints change the distance of each self-collision pair, (2, nq, P).

    A joint that moves both capsules of a pair moves them rigidly together and
    does not change their distance, so only the joints on the chain between
    the two capsules count: for capsules i (joint Ji) and k (joint Jk),
    ``masks[1][:, p]`` marks the joints that move k but not i (they act on k),
    ``masks[0][:, p]`` those that move i but not k.
    """
    key = (str(robot.urdf_path), robot.ee_frame, np.asarray(pairs).tobytes())
    hit = _MASKS.get(key)
    if hit is not None:
        return hit
    model = robot.model
    anc = []
    for c in robot.capsules:
        mask = np.zeros(robot.nq, dtype=bool)
        j = c.joint
        while j > 0:
            mask[model.joints[j].idx_q] = True
            j = model.parents[j]
        anc.append(mask)
    out = np.zeros((2, robot.nq, len(pairs)))
    for p, (i, k) in enumerate(np.asarray(pairs)):
        out[0, :, p] = anc[i] & ~anc[k]
        out[1, :, p] = anc[k] & ~anc[i]
    out.setflags(write=False)
    _MASKS[key] = out
    return out
