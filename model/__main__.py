"""``python -m model``: the experimenter's command line (see ``--help``)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

log = logging.getLogger("model")

NOT_YET = {
    "fit": "fit blendshape weights to a vertex capture (the capture-fitting issue)",
    "train": "train the audio-to-face model (the model issue)",
    "evaluate": "evaluate a model checkpoint (the model issue)",
    "predict": "predict a face track from speech with the bundled model (the model issue)",
}


def _summary(args) -> int:
    from . import FacegoodCorpus, load_rig
    from .summary import write_summary

    rig = load_rig(args.rig) if args.rig else load_rig_default(args.data_dir)
    corpus = FacegoodCorpus(args.data_dir)
    take = corpus.load(args.take)
    paths = write_summary(rig, take, args.out)
    log.info("rig %s: %d vertices, %d shapes", rig.name, rig.n_vertices, rig.n_shapes)
    log.info("take %s: %d frames at %g fps (%.1f s)", take.name, take.track.frames, take.fps, take.duration)
    for what, p in paths.items():
        log.info("wrote %s: %s", what, p)
    return 0


def load_rig_default(data_dir):
    from .ict import default_folder, load_ict_facekit

    return load_ict_facekit(default_folder(data_dir), progress=True)


def _fetch(args) -> int:
    from .fetch import fetch_data

    dest = fetch_data(args.dest, mirror=args.mirror, only=args.only or None)
    log.info("data directory ready: %s", dest)
    if args.dest is None:
        log.info("it is found automatically; or set FACESTUDY_DATA_DIR=%s", dest)
    return 0


def _verify(args) -> int:
    from .datadir import resolve_data_dir
    from .fetch import verify

    root, why = resolve_data_dir(args.data_dir)
    problems = verify(root, only=args.only or None)
    for p in problems:
        log.error("%s", p)
    log.info("%s (%s): %s", root, why, "all files verified" if not problems else f"{len(problems)} problem(s)")
    return 1 if problems else 0


def _data_dir(args) -> int:
    from .datadir import resolve_data_dir

    root, why = resolve_data_dir(args.data_dir)
    print(f"{root}\t({why})")
    return 0


def _not_yet(name):
    def run(args) -> int:
        log.error("'python -m model %s' is not implemented yet: %s", name, NOT_YET[name])
        return 2
    return run


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m model", description="The experimenter's tools: rigs, "
                                "takes, capture fitting and the audio-to-face model.")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def data_opt(sp):
        sp.add_argument("--data-dir", type=Path, help="data directory (default: $FACESTUDY_DATA_DIR, "
                        "the config file, ../shared/data beside the checkout, or the user cache)")

    s = sub.add_parser("summary", help="load the rig and one take; write a summary and a plot of its weights")
    data_opt(s)
    s.add_argument("--take", default="1114_2_01", help="FACEGOOD take (default: %(default)s)")
    s.add_argument("--rig", type=Path, help="FaceXModel folder or .gltf/.glb (default: the data directory's ICT-FaceKit)")
    s.add_argument("--out", type=Path, required=True, help="output folder")
    s.set_defaults(run=_summary)

    f = sub.add_parser("fetch-data", help="download the public source data, verifying SHA-256")
    f.add_argument("--dest", type=Path, help="target folder (default: the user cache's data folder)")
    f.add_argument("--mirror", help="base URL of a mirror with the data directory's layout")
    f.add_argument("--only", action="append", metavar="PREFIX", help="fetch only paths starting with PREFIX "
                   "(e.g. facegood/); repeatable")
    f.set_defaults(run=_fetch)

    v = sub.add_parser("verify-data", help="check the data directory's files against the SHA-256 registry")
    data_opt(v)
    v.add_argument("--only", action="append", metavar="PREFIX", help="check only paths starting with PREFIX")
    v.set_defaults(run=_verify)

    d = sub.add_parser("data-dir", help="print the data directory in use and why")
    data_opt(d)
    d.set_defaults(run=_data_dir)

    for name, what in NOT_YET.items():
        n = sub.add_parser(name, help=f"(not implemented yet) {what}")
        n.set_defaults(run=_not_yet(name))
    return p


def main(argv=None) -> int:
    args, extra = parser().parse_known_args(argv)
    if extra and args.command not in NOT_YET:
        parser().error(f"unrecognized arguments: {' '.join(extra)}")
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.run(args)
    except (OSError, ValueError, KeyError) as exc:
        log.error("%s", exc.args[0] if isinstance(exc, KeyError) and exc.args else exc)
        return 1


if __name__ == "__main__":
    sys.exit(main())
