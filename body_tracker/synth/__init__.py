# SPDX-License-Identifier: BSD-3-Clause
"""Synthetic CMU-MoBo-style sequences: the project's embedded default data.

:func:`synthesize` writes a complete MoBo directory (docs/formats.md §1), a Tsai
calibration file (§2) and the ground-truth joints (§3) of a person walking through a
cluttered room seen by three calibrated cameras.  Everything follows from ``seed``
(numpy Generators only), so the same seed gives byte-identical files.

One module per subsystem, each documenting what it draws from the seed and why:

- :mod:`.plan` - :func:`plan_sequence`: the person, gait, path, cameras and scene of
  a sequence, drawn but not yet imaged; the camera placement;
- :mod:`.person` - body shape, clothing textures, the triangulated surface;
- :mod:`.gait` - the foot-placement walking generator and the path;
- :mod:`.scene` - the room, its furniture and procedural materials;
- :mod:`.render` - image formation in one camera (ray-cast scene, rasterised person,
  exact Tsai distortion, optics and sensor);
- :mod:`.io` - :func:`synthesize`: the MoBo files written from a plan;
- :mod:`.stress` - :class:`Stress`: the stress suite (light changes, an occluder,
  same-colour clothing, body shapes, a second room), each a ``body-tracker synth`` option;
- :mod:`.texture` - colour and noise helpers shared by clothing and scene.
"""

from __future__ import annotations

from .io import SynthResult, synthesize

# internals the tests reach through ``synth.<name>``
from .person import _FOOT_SEMI, _person_surface  # noqa: F401
from .plan import (
    PIXEL_MM,
    SequencePlan,
    _fits,  # noqa: F401
    plan_sequence,
)
from .render import _View  # noqa: F401
from .stress import Stress, parse_stress

# The version of the rendered output, the demo's cache key (pipeline.py): bump it with
# every change that alters the files some seed renders (e.g. a new draw from a stream,
# a changed material or sensor model), and only then, so a cached sequence is reused
# exactly when it is still what this renderer writes.
RENDERER_VERSION = 1

__all__ = [
    "PIXEL_MM",
    "RENDERER_VERSION",
    "SequencePlan",
    "Stress",
    "SynthResult",
    "parse_stress",
    "plan_sequence",
    "synthesize",
]
