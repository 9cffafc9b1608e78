"""Which pairs of an arm's own bodies are checked for self-collision, and which joints move them."""

from __future__ import annotations

import numpy as np

from planner.world.capsule_distances import pair_distances
from robots import Robot

__all__ = ["self_collision_pairs", "self_pair_masks"]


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
