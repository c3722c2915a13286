# SPDX-License-Identifier: BSD-3-Clause
"""Relative limb weights (thesis §3.2.1): static x view-dependent, per camera.

The log-likelihood of one measurement sums, over limbs i, e_i log rho(m_i) with

    e_i = k * s_i (1 - |v_i . v_c|) / sum_j s_j (1 - |v_j . v_c|)

where s_i is the limb's static weight (Table 3.1), v_i its unit axis, v_c the unit
vector from the limb to the camera and k the number of limbs, so the weights of one
particle in one camera sum to k.  A limb seen along its axis has no silhouette and
weighs nothing; if every limb of a particle were seen end-on the weights fall back
to the static ones.

The tracker uses the thesis's static weights only when asked
(``TrackerConfig.static_weights``); by default every limb has static weight 1 and
only the view-dependent factor remains.  The thesis set its static weights from how
reliable each limb's measurements were in its own footage (head 19, torso 0.5).
Where that does not hold they hurt: a camouflaged head (hair against a wall of its
colour) then outweighs everything else, and the torso, the largest and steadiest
region, barely counts.  docs/experiments/synthetic.md, *Equal static limb weights*, gives
the accuracy with either on the synthetic sequences.
"""

from __future__ import annotations

import numpy as np


def limb_weights(static: np.ndarray, axes: np.ndarray, to_camera: np.ndarray) -> np.ndarray:
    """(N, L) exponents from static weights (L,), limb axes and view vectors (N, L, 3)."""
    return view_weights(static, np.abs(np.sum(axes * to_camera, axis=-1)))


def view_weights(static: np.ndarray, cosine: np.ndarray) -> np.ndarray:
    """(N, L) exponents from static weights (L,) and |v_i . v_c| (N, L)."""
    static = np.asarray(static, dtype=float)
    k = static.size
    view = 1.0 - cosine
    raw = static * np.clip(view, 0.0, 1.0)
    total = raw.sum(axis=-1, keepdims=True)
    fallback = np.broadcast_to(static, raw.shape)
    raw = np.where(total > 1e-12, raw, fallback)
    total = np.where(total > 1e-12, total, static.sum())
    return k * raw / total
