"""Benchmark: what a participant's machine could learn from a bundle about which stretches are
predicted, measured on a built study (the demo's by default):

1. file sizes: within each clip, does the larger file belong to the version with more predicted
   seconds? Measured on the render cache (what the files were before padding) and on the bundle
   (padded: every version of a clip the same size);
2. the frame-difference attack: decode both versions of a clip, take each frame's mean absolute
   difference; frames where exactly one version shows predicted motion are the "signal". The area
   under the ROC curve (AUC) of the difference as a detector, and the share of signal frames found
   at 1% false positives. A group bundle holds one version of each clip, so there the attack has
   nothing to compare.

    .venv/bin/python -m bench.blinding [--out demo-output/study]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path

import numpy as np


def _frames(path: Path, scale: int = 8) -> np.ndarray:
    from stimuli.rendering.encode import decode_frames

    frames = decode_frames(path)
    return np.stack([frames[i][::scale, ::scale].astype(np.float32).mean(axis=2) for i in sorted(frames)])


def _predicted_mask(entry, n: int) -> np.ndarray:
    m = np.zeros(n, bool)
    for iv in entry.predicted:
        m[iv.start_frame:iv.end_frame] = True
    return m


def auc(scores: np.ndarray, labels: np.ndarray) -> float:
    from scipy.stats import rankdata

    r = rankdata(scores)
    pos, neg = labels.sum(), (~labels).sum()
    return float((r[labels].sum() - pos * (pos + 1) / 2) / (pos * neg))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=Path("demo-output/study"), help="a build folder (OUT)")
    args = p.parse_args()
    from stimuli.bundle.key import read_key
    from stimuli.bundle.manifest import read_manifest

    key, m = read_key(args.out / "key"), read_manifest(args.out / "bundle")
    by_item: dict[str, list] = {}
    for e in key.entries.values():
        if not e.practice:
            by_item.setdefault(e.item, []).append(e)
    print(f"machine: {platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"build: {args.out} ({len(by_item)} clips x {key.raw['versions']} versions)")
    agree = {"render cache (unpadded)": [], "bundle (padded)": []}
    scores, labels = [], []
    for _, entries in sorted(by_item.items()):
        pred_s = [sum(i.end_s - i.start_s for i in e.predicted) for e in entries]
        cache = [args.out / "cache" / "renders" / f"{e.raw['render_digest']}.mp4" for e in entries]
        for label, sizes in (("render cache (unpadded)", [c.stat().st_size for c in cache]),
                             ("bundle (padded)", [m.stimulus(e.id).bytes for e in entries])):
            if len(set(sizes)) > 1:  # equal sizes order nothing
                agree[label].append(int(np.argmax(sizes)) == int(np.argmax(pred_s)))
            else:
                agree[label].append(None)
        a, b = (_frames(m.path(m.stimulus(e.id))) for e in entries[:2])
        n = min(len(a), len(b))
        diff = np.abs(a[:n] - b[:n]).mean(axis=(1, 2))
        scores.append(diff)
        labels.append(_predicted_mask(entries[0], n) ^ _predicted_mask(entries[1], n))
    for label, xs in agree.items():
        informative = [x for x in xs if x is not None]
        print(f"file sizes, {label}: sizes differ within {len(informative)} of {len(xs)} clips; the larger file "
              f"is the version with more predicted time in {sum(informative)} of them")
    s, lab = np.concatenate(scores), np.concatenate(labels)
    threshold = np.quantile(s[~lab], 0.99)
    print(f"frame-difference attack on the full bundle: AUC {auc(s, lab):.2f}; at 1% false positives it finds "
          f"{100 * np.mean(s[lab] > threshold):.0f}% of the {lab.sum()} frames that are predicted in one version")
    print("frame-difference attack on a group bundle: not possible (one version of each clip)")
    print(json.dumps({"auc": auc(s, lab), "found_at_1pct": float(np.mean(s[lab] > threshold))}))


if __name__ == "__main__":
    main()
