# SPDX-License-Identifier: BSD-3-Clause
"""Topic names: one builder, so that the nodes, the bags they play and the tools agree.

A camera's topics are ``[<prefix>/]<camera>/<leaf>``: ``image_raw`` and ``camera_info``
from a driver or the replay, ``synchronized/<camera>/image_raw`` from the synchronizer,
``overlay/<camera>/image_raw`` from the tracker.  Node-side names are relative (so a
node's namespace and remappings apply); bags hold absolute ones.
"""

from __future__ import annotations

SYNCHRONIZED = "synchronized"
OVERLAY = "overlay"


def camera_topic(
    camera: str, leaf: str = "image_raw", prefix: str = "", absolute: bool = False
) -> str:
    parts = [t for t in prefix.strip("/").split("/") if t] + [camera, leaf]
    name = "/".join(parts)
    return "/" + name if absolute else name
