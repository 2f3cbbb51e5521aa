"""The build's cache: what a prediction or a rendered clip depends on, as a digest, and the files
stored under it.

``OUT/cache/predictions/<digest>.npz`` holds a prediction (a track .npz, :mod:`model.tracks.track`), the
digest covering the checkpoint's SHA-256 and the avatar voice; ``OUT/cache/renders/<digest>.mp4``
holds a rendered clip, the digest covering everything its pixels and sound depend on (the rig
weights shown, head poses, the mix, the rig, render and encode settings, and
:data:`RENDERER_VERSION`). An unchanged clip is reused; a changed input re-renders exactly the
clips it reaches. Files enter the cache under their final name only when complete.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from model.tracks.track import WeightTrack, load_npz, save_npz

#: Bump when rendering or encoding changes what a clip looks like, so cached renders are redone.
RENDERER_VERSION = 4  # 2: ICT eyes with their layers; framing derived from the avatar; 3: an area-weighted
# box filter (PIL's BOX at 1.5x averaged every other pair of pixels and sampled the rest), culled back faces;
# 4: the lights compiled into the shader (a few values in a million 1 level apart, so a build from scratch
# and one from the cache still give the same bytes)


def digest(*parts) -> str:
    """SHA-256 over arrays (dtype, shape and bytes) and JSON-able values, in order."""
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            h.update(str(p.dtype).encode() + str(p.shape).encode())
            h.update(np.ascontiguousarray(p).tobytes())
        else:
            h.update(json.dumps(p, sort_keys=True, default=str).encode())
        h.update(b"\x00")
    return h.hexdigest()


def checkpoint_digest(checkpoint) -> str:
    """SHA-256 of the checkpoint file (``"bundled"`` for the bundled model)."""
    from model.provenance import sha256_file

    return sha256_file(checkpoint.path) if checkpoint.path else "bundled"


def predicted_track(checkpoint, material, cache: Path) -> WeightTrack:
    """The model's prediction from a clip's avatar voice (cached by checkpoint and voice)."""
    from model.speech.predict import predict_audio

    key = digest("prediction", checkpoint_digest(checkpoint), material.voice.samples, material.voice.sr,
                 material.frames)
    path = cache / "predictions" / f"{key}.npz"
    if path.is_file():
        return load_npz(path)
    track = predict_audio(checkpoint, material.voice, frames=material.frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_npz(track, path)
    return track


def render_digest(study, rig, composed) -> str:
    """The digest a composed stimulus's render is stored under (module docstring)."""
    return digest("render", RENDERER_VERSION, rig.fingerprint.sha256, asdict(replace(study.render, workers=0)),
                  asdict(study.encode), composed.rig_weights, composed.poses.astype(np.float32), composed.mix)


def render_path(cache: Path, render_digest_: str) -> Path:
    return cache / "renders" / f"{render_digest_}.mp4"
