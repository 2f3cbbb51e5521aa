"""``python -m stimuli``: build blinded stimulus bundles from a study definition."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from conventions import cli
from conventions.errors import InputError

log = logging.getLogger("stimuli")


def _build(args) -> int:
    from stimuli.build import build

    report = build(args.study, args.out, replace_existing=args.replace, progress=not args.quiet,
                   previews=not args.no_previews, workers=args.workers)
    log.info("bundle: %s (for participant machines)", report.manifest.parent)
    log.info("key:    %s (keep it with the experimenter)", report.key)
    log.info("rendered %d stimulus file(s) (%d frames), reused %d; %s", len(report.rendered),
             report.frames_rendered, len(report.reused),
             ", ".join(f"{k} {v:.1f} s" for k, v in report.seconds.items()))
    return 0


def _check(args) -> int:
    from stimuli.build_plan import plan
    from stimuli.design.schedule import predicted_coverage

    p = plan(args.study)
    log.info("study %s: %d stimuli from %d clip(s), %d version(s); driven shapes: %s", p.study.study_id,
             len(p.stimuli), len(p.study.clips), p.study.versions, ", ".join(p.driven))
    if len(p.conditions) > 1:
        log.info("conditions: %s", "; ".join(f"{c.name} ({c.spec.source})" for c in p.conditions))
    log.info("tests, in order: %s", ", ".join(k for k, _ in p.study.tests))
    by_clip: dict = {}
    for s in p.stimuli:
        by_clip.setdefault(s.clip.where, []).append(s)
    for where, items in by_clip.items():
        s0 = items[0]
        cover = predicted_coverage([s.schedule for s in items], s0.material.duration, s0.clip.schedule)
        log.info("%s %s: %.2f s, %d version(s), %.0f%% of the eligible time predicted in some version",
                 where, s0.clip.name, s0.material.duration, len(items), 100 * cover)
    from stimuli.design.speech import balance_lines

    for line in balance_lines(p.stimuli):
        log.info("speech balance, %s", line)
    log.info("all inputs are valid; nothing was rendered")
    return 0


def _verify(args) -> int:
    from stimuli.bundle.manifest import read_manifest, verify_bundle

    m = read_manifest(args.bundle)
    verify_bundle(m)
    log.info("%s: %d stimuli (+ practice) match the manifest (stimulus set %s)", args.bundle, len(m.stimuli),
             m.stimulus_set[:12])
    return 0


def _group_bundle(args) -> int:
    from stimuli.assemble import write_group_bundle
    from stimuli.bundle.manifest import read_manifest

    out = write_group_bundle(args.bundle, args.group, args.out)
    m = read_manifest(out)
    log.info("%s: group %d's %d stimuli (+ practice) only; for a machine or server that serves that group",
             out, args.group, len(m.stimuli))
    return 0


def _weights(text: str | None) -> dict[str, float]:
    """``jawOpen=0.6,eyeBlinkLeft=1`` as a dict (names checked when rendering)."""
    out = {}
    for item in filter(None, (text or "").split(",")):
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value) if sep else 1.0
        except ValueError:
            raise InputError(f"--weights: {item!r} is not NAME=VALUE with a number VALUE in [0, 1]") from None
    return out


def _render_settings(args):
    from dataclasses import replace

    from stimuli.rendering.render import RenderSettings

    settings = RenderSettings()
    if args.study:
        from stimuli.design.study import load_study

        settings = load_study(args.study).render
    size = {k: v for k, v in (("width", args.width), ("height", args.height)) if v}
    return replace(settings, workers=1, **size)


def _data_path(value: str) -> Path:
    from model.datadir import data_path

    return data_path(value)


def _rig_argument(parser) -> None:
    parser.add_argument("rig", type=_data_path, help="ICT-FaceKit FaceXModel folder or .gltf/.glb/.vrm avatar "
                        "(data:ict-facekit/FaceXModel: in the data directory)")


def _render_frame(args) -> int:
    from PIL import Image

    from conventions.files import atomic_path
    from model import load_rig
    from stimuli.rendering.framing import framing
    from stimuli.rendering.render import render_frame

    rig = load_rig(args.rig)
    settings = _render_settings(args)
    image = render_frame(rig, _weights(args.weights), settings)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out) as tmp:
        Image.fromarray(image).save(tmp, format="PNG")
    f = framing(rig, settings)
    log.info("%s: %s (%d shapes, units %s), %dx%d; framed y %.4g to %.4g, pivot (%.3g, %.3g, %.3g) %s, from %s",
             args.out, rig.name, rig.n_shapes, rig.units, settings.width, settings.height, f.bottom, f.top,
             *f.pivot, rig.units, f.source)
    return 0


def _export_gltf(args) -> int:
    from model import load_rig
    from model.rigs.gltf import write_gltf
    from stimuli.rendering.looks import export_materials

    rig = load_rig(args.rig)
    scale = args.scale if args.scale is not None else (0.01 if rig.units == "cm" else 1.0)
    shapes = [s.strip() for s in args.shapes.split(",")] if args.shapes else None
    path = write_gltf(rig, args.out, export_materials(rig), scale=scale, shapes=shapes)
    log.info("wrote %s (%.1f MB): %s in metres (x %g), %d morph targets, its materials and look", path,
             path.stat().st_size / 1e6, rig.name, scale, len(shapes or rig.shape_names))
    return 0


def parser() -> argparse.ArgumentParser:
    p = cli.parser("python -m stimuli", "Build blinded stimulus bundles (videos + "
                                "manifest for participants, a hidden key for the analyst) from a study TOML.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    b = sub.add_parser("build", help="validate, render and write OUT/bundle and OUT/key")
    b.add_argument("study", type=Path, help="study definition (.toml; see examples/demo-study.toml)")
    b.add_argument("--out", type=Path, required=True, help="output folder")
    b.add_argument("--replace", action="store_true", help="replace a bundle of other stimuli in OUT "
                   "(its key is archived in OUT/key/archive)")
    b.add_argument("--workers", type=int, help="rendering processes (default: the study's render.workers)")
    b.add_argument("--no-previews", action="store_true", help="skip the timeline and frame previews")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    b.set_defaults(run=_build)
    c = sub.add_parser("check", help="validate a study and draw its schedules without rendering")
    c.add_argument("study", type=Path, help="study definition (.toml)")
    c.set_defaults(run=_check)
    v = sub.add_parser("verify", help="check a bundle's files against its manifest (SHA-256)")
    v.add_argument("bundle", type=Path, help="bundle folder (OUT/bundle)")
    v.set_defaults(run=_verify)
    rf = sub.add_parser("render-frame", help="render one frame of an avatar with the study pipeline's camera, "
                        "lights and shader (a look before a long build)")
    _rig_argument(rf)
    rf.add_argument("--out", type=Path, required=True, help="PNG to write")
    rf.add_argument("--weights", help="ARKit-named weights, e.g. jawOpen=0.6,eyeBlinkLeft=1 (default: neutral)")
    rf.add_argument("--study", type=Path, help="use this study file's [render] settings")
    rf.add_argument("--width", type=int, help="image width in pixels (default: the settings')")
    rf.add_argument("--height", type=int, help="image height in pixels")
    rf.set_defaults(run=_render_frame)
    eg = sub.add_parser("export-gltf", help="export a rig as glTF with its morph targets and its look (ICT: in "
                        "metres, eyes included), for other tools")
    _rig_argument(eg)
    eg.add_argument("--out", type=Path, required=True, help="output .glb (or .gltf with a .bin beside it)")
    eg.add_argument("--shapes", help="comma-separated ARKit names to export (default: all)")
    eg.add_argument("--scale", type=float, help="length scale (default: 0.01 for a rig in cm, else 1)")
    eg.set_defaults(run=_export_gltf)
    g = sub.add_parser("group-bundle", help="write a bundle holding one participant group's clips only (no two "
                       "versions of a clip side by side; see docs/guide-operator.md)")
    g.add_argument("bundle", type=Path, help="the full bundle (OUT/bundle)")
    g.add_argument("--group", type=int, required=True, help="participant group (1, 2, ...)")
    g.add_argument("--out", type=Path, required=True, help="new folder for the group's bundle")
    g.set_defaults(run=_group_bundle)
    return p


def main(argv=None) -> int:
    return cli.main(parser(), argv, "stimuli")


if __name__ == "__main__":
    sys.exit(main())
