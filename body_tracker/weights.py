"""Relative limb weights (thesis §3.2.1): static x view-dependent, per camera.

The log-likelihood of one measurement sums, over limbs i, e_i log rho(m_i) with

    e_i = k * s_i (1 - |v_i . v_c|) / sum_j s_j (1 - |v_j . v_c|)

where s_i is the limb's static weight (Table 3.1), v_i its unit axis, v_c the unit
vector from the limb to the camera and k the number of limbs, so the weights of one
particle in one camera sum to k.  A limb seen along its axis has no silhouette and
weighs nothing; if every limb of a particle were seen end-on the weights fall back
to the static ones.
"""

from __future__ import annotations

import numpy as np


def limb_weights(static: np.ndarray, axes: np.ndarray, to_camera: np.ndarray) -> np.ndarray:
    """(N, L) exponents from static weights (L,), limb axes and view vectors (N, L, 3)."""
    static = np.asarray(static, dtype=float)
    k = static.size
    view = 1.0 - np.abs(np.sum(axes * to_camera, axis=-1))
    raw = static * np.clip(view, 0.0, 1.0)
    total = raw.sum(axis=-1, keepdims=True)
    fallback = np.broadcast_to(static, raw.shape)
    raw = np.where(total > 1e-12, raw, fallback)
    total = np.where(total > 1e-12, total, static.sum())
    return k * raw / total
