"""Experimenter previews, written beside the key (they reveal the schedule; never in the bundle).

- ``previews/<clip>-v<version>-timeline.png``: the main mouth shapes over time, captured vs
  predicted vs composed, predicted intervals shaded, crossfades and catch intervals marked;
- ``previews/<clip>-v<version>-frames.png``: a contact sheet of decoded frames from the rendered
  clip, each labelled with its time and what drives the face there;
- ``schedules.csv``: one row per interval (tidy): stimulus, clip, version, kind, start_s, end_s.
"""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np

from conventions.files import atomic_path
from stimuli.composition.compose import frame_range, transition_zones

COLORS = {"captured": "#1f77b4", "predicted": "#d62728", "composed": "#222222"}


def _main_shapes(names, weights: np.ndarray, k: int = 3) -> list[int]:
    """The k most varying columns, jawOpen first when present."""
    order = list(np.argsort(-weights.std(axis=0)))
    if "jawOpen" in names:
        j = names.index("jawOpen")
        order.remove(j)
        order.insert(0, j)
    return order[:k]


def timeline_figure(composed, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = composed.planned
    sched = p.schedule
    driven = [n for n in composed.predicted.names if n in composed.captured.names]
    cap = composed.captured.select(driven).weights
    pred = composed.predicted.select(driven).weights
    shown = composed.shown.select(driven).weights
    cols = _main_shapes(driven, cap)
    t = composed.captured.times()
    fig, axes = plt.subplots(len(cols), 1, figsize=(11, 1.8 * len(cols) + 0.8), sharex=True, squeeze=False)
    for ax, j in zip(axes[:, 0], cols, strict=True):
        for a, b in sched.predicted:
            ax.axvspan(a, b, color=COLORS["predicted"], alpha=0.12, lw=0)
        for a, b in transition_zones(sched.predicted, p.clip.schedule.crossfade):
            ax.axvspan(a, b, color="#999999", alpha=0.35, lw=0)
        for c in sched.catch:
            ax.axvspan(c.start, c.end, color="#ff9900", alpha=0.25, lw=0)
        ax.plot(t, cap[:, j], color=COLORS["captured"], lw=1, label="captured")
        ax.plot(t, pred[:, j], color=COLORS["predicted"], lw=1, label="predicted")
        ax.plot(t, shown[:, j], color=COLORS["composed"], lw=1.2, ls="--", label="shown")
        ax.set_ylabel(driven[j], fontsize=8)
        ax.set_ylim(-0.02, max(0.2, float(max(cap[:, j].max(), pred[:, j].max()))) * 1.05)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1, 0].set_xlabel("clip time (s)  - shaded red: predicted; grey: crossfades; orange: catch")
    fig.suptitle(f"{p.clip.name} version {p.version} ({p.id})" + (" - practice" if p.practice else ""), fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    return path


def contact_sheet(composed, video: Path, path: Path, n: int = 8) -> Path:
    """Frames from the rendered clip: the middle of each predicted interval and of the captured
    stretches between them, up to ``n``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stimuli.rendering.encode import decode_frames

    p = composed.planned
    fps, frames = p.material.fps, p.material.frames
    bounds = [0.0] + [x for a, b in p.schedule.predicted for x in (a, b)] + [frames / fps]
    mids = [0.5 * (a + b) for a, b in pairwise(bounds)][:n]
    idx = sorted({min(frames - 1, int(m * fps)) for m in mids})
    images = decode_frames(video, idx)
    cols = min(4, len(idx))
    rows = int(np.ceil(len(idx) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.2 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, i in zip(axes.ravel(), idx, strict=False):  # the grid may have spare cells
        inside = any(frame_range(iv, fps)[0] <= i < frame_range(iv, fps)[1] for iv in p.schedule.predicted)
        ax.imshow(images[i])
        ax.set_title(f"{i / fps:.2f} s - {'predicted' if inside else 'captured'}", fontsize=8,
                     color=COLORS["predicted"] if inside else COLORS["captured"])
    fig.suptitle(f"{p.clip.name} version {p.version}", fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    return path


def schedule_table(plan_):
    """Tidy table of every interval of every stimulus (pandas DataFrame)."""
    import pandas as pd

    rows = []
    for p in plan_.stimuli:
        base = {"stimulus": p.id, "clip": p.clip.name, "item": p.item, "version": p.version, "practice": p.practice,
                "duration_s": p.material.duration}
        for a, b in p.schedule.predicted:
            rows.append({**base, "kind": "predicted", "start_s": a, "end_s": b})
        for a, b in transition_zones(p.schedule.predicted, p.clip.schedule.crossfade):
            rows.append({**base, "kind": "transition", "start_s": a, "end_s": b})
        for c in p.schedule.catch:
            rows.append({**base, "kind": f"catch:{c.kind}", "start_s": c.start, "end_s": c.end})
    return pd.DataFrame(rows)


def write_previews(plan_, composed: dict, renders: dict, key_dir: Path) -> list[Path]:
    out = key_dir / "previews"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for p in plan_.stimuli:
        stem = f"{p.clip.name}-v{p.version}"
        written.append(timeline_figure(composed[p.id], out / f"{stem}-timeline.png"))
        written.append(contact_sheet(composed[p.id], renders[p.id], out / f"{stem}-frames.png"))
    table = schedule_table(plan_)
    with atomic_path(key_dir / "schedules.csv") as tmp:
        table.to_csv(tmp, index=False, float_format="%.4f")
    written.append(key_dir / "schedules.csv")
    return written
