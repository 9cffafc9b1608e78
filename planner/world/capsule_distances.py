"""Distances between two sets of capsules (arm against arm, or an arm against itself)."""

from __future__ import annotations

import numpy as np

from planner import ssv
from planner.ssv.batch import kernel_backend

__all__ = ["pair_distances"]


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

    With the compiled kernels (:func:`planner.ssv.kernel_backend`) the gather
    happens in the compiled loop (:func:`planner.ssv.compiled.capsule_pair_distances`,
    bit for bit the same values).
    """
    if kernel_backend() == "numba":
        from planner.ssv.compiled import capsule_pair_distances

        return capsule_pair_distances(seg_a, radii_a, seg_b, radii_b, pairs)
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
