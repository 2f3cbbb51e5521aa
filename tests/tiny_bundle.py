"""A tiny real bundle for the participant-app tests: three clips of 1.5 s and a practice clip
whose frames show their own index as a grey level, two groups, written with stimuli.bundle.manifest's
writers."""

from __future__ import annotations

import numpy as np

from stimuli.bundle.manifest import SessionSettings, Stimulus, manifest_document, read_manifest, write_manifest

FPS = 30.0


def make_bundle(root, seconds=(1.5, 1.5, 1.5), practice=1.0):
    """A bundle in the manifest format (stimuli/bundle/manifest.py): two groups, three clips, a practice."""
    from stimuli.rendering.encode import write_mp4

    (root / "clips").mkdir(parents=True)
    records = []
    for k, sec in enumerate(list(seconds) + [practice]):
        sid = f"s{k:02d}test"
        n = int(round(sec * FPS))
        frames = [np.full((48, 64, 3), (3 * i) % 256, np.uint8) for i in range(n)]
        path = root / "clips" / f"{sid}.mp4"
        write_mp4(path, iter(frames), n, FPS, np.zeros(int(sec * 16000), np.float32), 16000)
        records.append(Stimulus.from_file(sid, f"c{k + 1:02d}", path, f"clips/{sid}.mp4", sec, n, FPS))
    practice_rec = records.pop()
    ids = [r.id for r in records]
    write_manifest(root, manifest_document(
        "qt-test", records, [{"group": 1, "stimuli": ids}, {"group": 2, "stimuli": ids[::-1]}], practice=practice_rec,
        instructions="Hold Space when it looks odd.", consent="Agree?", session=SessionSettings(break_every=2)))
    return read_manifest(root)
