"""Camera framing and the head-motion pivot, derived from the avatar so that any rig, in any units,
is framed alike: head and neck, the head turning about the top of its neck.

From the rig's neutral shape: ``top`` = the head's highest point; ``chin`` = the lowest point that
``jawOpen`` moves by at least 5% of its largest motion (the lowest vertex of the face without a
jaw shape); ``h = top - chin``. Then the frame spans ``chin - 0.0434 h`` to ``top + 0.018 h``
vertically, and the pivot lies at ``chin + 0.2623 h`` on the head's centre line, 0.307 of the way
from the back of the head to its front, unless the rig names a neck node (a glTF skeleton's
``Neck`` joint, VRM's ``neck``), whose position is then the pivot. The factors reproduce, for the
ICT-FaceKit head, the framing this project used when it was written for ICT alone (15 to -14.5 cm,
pivot (0, -6, -2) cm), so ICT renders are unchanged; a glTF export of the same head in metres is
framed identically. ``RenderSettings.frame_top``, ``frame_bottom`` and ``pivot`` override them (rig
units), e.g. in a study file's ``[render]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TOP_MARGIN, BOTTOM_MARGIN, PIVOT_HEIGHT, PIVOT_DEPTH = 0.018, 0.0434, 0.2623, 0.307
NECK_NAMES = ("neck", "j_bip_c_neck", "mixamorig:neck", "cc_base_necktwist01")


@dataclass(frozen=True)
class Framing:
    top: float  # rig y at the top of the frame (rig units)
    bottom: float  # rig y at the bottom of the frame
    pivot: tuple[float, float, float]  # what the head rotates about (rig units)
    source: str  # how it was found (for logs and frame sheets)


def derive(rig) -> Framing:
    """The framing of the module docstring, from the rig alone."""
    v = rig.neutral.astype(np.float64)
    top = float(v[:, 1].max())
    moved = None
    if rig.supports("jawOpen"):
        d = np.linalg.norm(np.tensordot(rig.shape_matrix(["jawOpen"])[0], rig.deltas, axes=(0, 0)), axis=1)
        if d.max() > 0:
            moved = d > 0.05 * d.max()
    chin = float(v[moved, 1].min()) if moved is not None and moved.any() else float(v[:, 1].min())
    h = max(top - chin, 1e-9)
    head = v[v[:, 1] >= chin]
    x = 0.5 * float(head[:, 0].min() + head[:, 0].max())
    z0, z1 = float(head[:, 2].min()), float(head[:, 2].max())
    pivot = (x, chin + PIVOT_HEIGHT * h, z0 + PIVOT_DEPTH * (z1 - z0))
    source = "the head's bounds and jaw"
    for name, position in getattr(rig, "joints", {}).items():
        if name.lower() in NECK_NAMES:
            pivot, source = tuple(float(c) for c in position), f"the head's bounds and its {name!r} node"
            break
    return Framing(top + TOP_MARGIN * h, chin - BOTTOM_MARGIN * h, pivot, source)


def framing(rig, settings) -> Framing:
    """The derived framing with the settings' overrides (``frame_top``, ``frame_bottom``, ``pivot``)."""
    f = derive(rig)
    return Framing(f.top if settings.frame_top is None else float(settings.frame_top),
                   f.bottom if settings.frame_bottom is None else float(settings.frame_bottom),
                   f.pivot if settings.pivot is None else tuple(float(c) for c in settings.pivot),
                   f.source if settings.frame_top is None and settings.pivot is None else "the study's [render]")
