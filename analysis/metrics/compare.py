"""Systems against captured motion, by the field's metrics (``python -m analysis metrics``): each
predicted vertex sequence's LVE, MVE and FDD (:mod:`.vertex`) and, with the speech audio, the
lip-sync offset of the capture and of each system (:mod:`.lipsync`); blendshape systems'
weight tracks through a rig (:mod:`.rig`). The format of its output is owned here.

**metrics.json** (``format = "facestudy.metrics"``, ``schema_version = 1``)::

    created, units (the template's), fps, template {path, vertices}, captured {path, frames},
    lips {path, vertices}, upper {path, vertices}, audio {path} | null,
    captured_lipsync {offset_frames, offset_s, peak_correlation, max_lag_frames} | null,
    systems: [ {name, path, frames, cut, lve, lve_root, mve, fdd, fdd_abs,
                lipsync {offset_frames, offset_s, peak_correlation, max_lag_frames} | null} ],
    warnings: [ ... ]   (sequences cut to the shorter, as the papers do)

**metrics.csv**: one row per system with the same figures (the table a paper reports).
"""

from __future__ import annotations

import datetime
import logging
from dataclasses import asdict
from pathlib import Path

import numpy as np

from conventions.files import write_json_atomic, write_text_atomic
from conventions.formats import header

from .lipsync import envelope, mouth_opening, offset
from .sequences import SequenceError, read_regions, read_sequence, read_template
from .vertex import metrics

METRICS_FORMAT = "facestudy.metrics"
METRICS_VERSION = 1
COLUMNS = ("name", "frames", "cut", "lve", "lve_root", "mve", "fdd", "fdd_abs", "lipsync_offset_frames",
           "lipsync_peak_correlation")
log = logging.getLogger("analysis.metrics")


def _read_audio(path: Path):
    """(mono samples, rate) of a WAV or FLAC file (soundfile, as the model reads speech)."""
    try:
        import soundfile
    except ImportError:
        raise SequenceError(f"{path}: reading audio needs soundfile (pip install soundfile)") from None
    try:
        data, rate = soundfile.read(str(path), always_2d=True)
    except RuntimeError as exc:
        raise SequenceError(f"{path}: not a readable audio file ({exc})") from None
    return data.mean(axis=1), int(rate)


def compare(template, captured, predicted: dict[str, Path], fps: float | None, lips, upper,
            audio=None, rig=None) -> dict:
    """The metrics.json document (module docstring) of the systems ``predicted`` (name -> file)
    against ``captured``, on ``template``; ``lips``, ``upper``: region files; ``audio``: the
    speech, for the lip-sync offsets. With ``rig`` (a path, or "ict"), the files are weight
    tracks, turned into vertices through the rig (:mod:`.rig`): its neutral face is the template
    and, unless region files are given, its shapes give the regions."""
    if rig is not None:
        from . import rig as rigs

        r = rigs.load(rig)
        tpl, template = np.asarray(r.neutral, float), f"rig {r.name} (neutral)"

        def read(path, fps_):
            return rigs.read_track(r, path, fps_)

        found = rigs.regions(r) if lips is None or upper is None else (None, None)
        lip_idx = read_regions(lips, len(tpl)) if lips is not None else found[0]
        upper_idx = read_regions(upper, len(tpl)) if upper is not None else found[1]
        lips, upper = lips or f"rig {r.name}: lip shapes", upper or f"rig {r.name}: brow shapes"
    else:
        if template is None or lips is None or upper is None:
            raise SequenceError("vertex sequences need --template, --lip-vertices and --upper-vertices (or --rig "
                                "for weight tracks)")
        tpl = read_template(template)

        def read(path, fps_):
            return read_sequence(path, fps_, len(tpl))

        lip_idx, upper_idx = read_regions(lips, len(tpl)), read_regions(upper, len(tpl))
    gt = read(captured, fps)
    warnings = []
    env = None
    if audio is not None:
        samples, rate = _read_audio(Path(audio))
        env = envelope(samples, rate, gt.fps, gt.frames)

    def sync(seq):
        if env is None:
            return None
        try:
            return asdict(offset(env, mouth_opening(seq.vertices, lip_idx), seq.fps))
        except ValueError as exc:  # too short, or nothing moves: said, not raised
            warnings.append(f"{seq.path}: {exc}")
            log.warning(warnings[-1])
            return None

    systems = []
    for name, path in predicted.items():
        seq = read(path, gt.fps if fps is None else fps)
        if seq.fps != gt.fps:
            raise SequenceError(f"{path}: {seq.fps:g} frames/s, the capture {gt.fps:g}; resample one of them first")
        m = metrics(gt.vertices, seq.vertices, tpl, lip_idx, upper_idx)
        if m.cut:
            warnings.append(f"{name}: {seq.frames} frames against the capture's {gt.frames}; both cut to {m.frames}")
            log.warning(warnings[-1])
        systems.append({"name": name, "path": str(path), **m.as_dict(), "lipsync": sync(seq)})
    return {**header(METRICS_FORMAT, METRICS_VERSION),
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "units": "the template's", "fps": gt.fps,
            "template": {"path": str(template), "vertices": len(tpl)},
            "captured": {"path": str(captured), "frames": gt.frames},
            "lips": {"path": str(lips), "vertices": len(lip_idx)},
            "upper": {"path": str(upper), "vertices": len(upper_idx)},
            "audio": {"path": str(audio)} if audio is not None else None,
            "captured_lipsync": sync(gt), "systems": systems, "warnings": warnings}


def write_metrics(doc: dict, out) -> Path:
    """Write ``out/metrics.json`` and ``out/metrics.csv`` (module docstring); the JSON's path."""
    import csv
    import io

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for s in doc["systems"]:
        sync = s["lipsync"] or {}
        w.writerow([s["name"], s["frames"], s["cut"], *(f"{s[k]:.6g}" for k in ("lve", "lve_root", "mve", "fdd",
                                                                                "fdd_abs")),
                    sync.get("offset_frames", ""), f"{sync['peak_correlation']:.4f}" if sync else ""])
    write_text_atomic(out / "metrics.csv", buf.getvalue())
    return write_json_atomic(out / "metrics.json", doc, indent=1)
