"""``python -m model``: the experimenter's command line (see ``--help``)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

log = logging.getLogger("model")

def _summary(args) -> int:
    from . import FacegoodCorpus
    from .summary import write_summary

    rig = _rig(args)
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


def _rig(args):
    from . import load_rig

    return load_rig(args.rig) if args.rig else load_rig_default(args.data_dir)


def _write_json(path: Path, data: dict) -> Path:
    import json

    from .files import write_text_atomic

    return write_text_atomic(path, json.dumps(data, indent=2))


def _simulate(args) -> int:
    import numpy as np

    from . import FacegoodCorpus
    from .livelink import write_livelink_csv
    from .shapes import shape_set
    from .simulate import KinectNoise, simulate_capture

    rig = _rig(args)
    take = FacegoodCorpus(args.data_dir).load(args.take)
    track = take.track.select([n for n in shape_set(args.shapes) if n in take.track.names])
    first = int(round(args.start * track.fps))
    last = track.frames if args.seconds is None else min(track.frames, first + int(round(args.seconds * track.fps)))
    if first >= last:
        raise ValueError(f"--start {args.start} s is past the end of take {take.name} ({take.duration:.1f} s)")
    sim = simulate_capture(rig, track.slice_frames(first, last), noise=KinectNoise(seed=args.seed))
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    np.save(out / "capture.npy", sim.capture.vertices)
    np.savetxt(out / "index_map.txt", sim.capture.rig_index, fmt="%d")
    write_livelink_csv(sim.truth, out / "truth.csv")
    sim.head_pose.save(out / "truth.headpose.npz")
    _write_json(out / "simulation.json", {"take": take.name, "start_s": args.start, "frames": sim.capture.frames,
                                          "rig": rig.fingerprint.as_dict(), **sim.record()})
    log.info("simulated %d frames of %d vertices from take %s into %s", sim.capture.frames,
             sim.capture.vertices.shape[1], take.name, out)
    return 0


def _fit(args) -> int:
    import numpy as np

    from .capture import VertexCapture, load_capture_vertices, read_index_map
    from .fit_capture import CaptureFitter, fit_npy_file, processed_frame, weight_errors
    from .provenance import fingerprint_files
    from .fit_figure import fit_figure
    from .livelink import read_livelink_csv, write_livelink_csv
    from .shapes import shape_set

    rig = _rig(args)
    options = dict(method=args.method, filter=not args.no_filter, k=args.k, h=args.h, align=not args.no_align,
                   damping=args.damping, smoothness=args.smoothness, symmetry=args.symmetry)
    shapes = shape_set(args.shapes)
    if args.missing == "hold" and args.capture.suffix.lower() == ".npy":
        # causal: stream the capture from disk in chunks, in bounded memory
        vertices = np.load(args.capture, mmap_mode="r")
        index = read_index_map(args.index_map) if args.index_map else None
        probe = VertexCapture(np.zeros((1, vertices.shape[1], 3)), args.fps, index, str(args.capture))
        fitter = CaptureFitter.for_capture(rig, shapes, probe, **options)
        result = fit_npy_file(fitter, args.capture, args.fps, progress=True)
        fingerprint = fingerprint_files([args.capture] + ([args.index_map] if args.index_map else []))
    else:
        capture = load_capture_vertices(args.capture, args.fps, index_map=args.index_map)
        fitter = CaptureFitter.for_capture(rig, shapes, capture, **options)
        result = fitter.fit(capture, missing=args.missing, progress=True)
        vertices, fingerprint = capture.vertices, capture.fingerprint
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_livelink_csv(result.track, args.out)
    report = {"capture": fingerprint.as_dict(), "rig": rig.fingerprint.as_dict(), "settings": result.settings,
              "frames": result.track.frames, "fps": result.track.fps,
              "frames_with_filled_vertices": result.flagged_frames.tolist(),
              "objective": {"median": float(np.median(result.objective)), "max": float(result.objective.max()),
                            "units": f"{rig.units}^2"}}
    stem = args.out.with_suffix("")
    if result.head_pose is not None:
        report["head_pose_file"] = result.head_pose.save(Path(f"{stem}.headpose.npz")).name
    if args.truth:
        report["error_vs_truth"] = weight_errors(result.track, read_livelink_csv(args.truth, fps=args.fps))
        log.info("mean absolute weight error against %s: %.4f", args.truth, report["error_vs_truth"]["mean_abs"])
    if args.figure:
        frame = args.figure_frame
        if frame is None:
            frame = int(np.argmax(result.track.weights.sum(axis=1)))  # the most expressive frame
        captured = processed_frame(fitter, vertices, result, frame, args.missing)
        fit_figure(rig, result.track.names, result.track.weights[frame], captured, fitter.observed, args.figure,
                   title=f"{Path(args.capture).name}, frame {frame} ({frame / args.fps:.2f} s)")
        report["figure"] = {"path": str(args.figure), "frame": frame}
        log.info("wrote the figure: %s", args.figure)
    _write_json(Path(f"{stem}.fit.json"), report)
    log.info("wrote %s (%d frames, %d shapes) and %s.fit.json", args.out, result.track.frames,
             len(result.track.names), stem.name)
    if len(result.flagged_frames):
        log.warning("%d frame(s) had missing vertices, filled by %r (listed in the report)",
                    len(result.flagged_frames), args.missing)
    return 0


def _train(args) -> int:
    import shlex

    from . import FacegoodCorpus
    from .train import TrainConfig, train

    cfg = TrainConfig.from_toml(args.config, seed=args.seed, max_epochs=args.max_epochs, max_minutes=args.max_minutes)
    command = "python -m model " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    path = train(cfg, FacegoodCorpus(args.data_dir), args.out, resume=args.resume, command=command)
    log.info("wrote %s (metrics per epoch in %s)", path, args.out / "metrics.jsonl")
    return 0


def _evaluate(args) -> int:
    from . import FacegoodCorpus
    from .checkpoint import load_checkpoint
    from .evaluate import evaluate

    ck = load_checkpoint(args.checkpoint)
    summary, _ = evaluate(ck, FacegoodCorpus(args.data_dir), args.takes, train_takes=args.train_takes, out_dir=args.out)
    import pandas as pd

    with pd.option_context("display.width", 160, "display.max_columns", 20, "display.precision", 4):
        print(summary[["take", "method", "mse", "rel_mse", "jaw_r", "jaw_lag_frames", "jitter",
                       "jitter_silence", "captured_jitter_silence"]].to_string(index=False))
    log.info("wrote %s/summary.csv, per_shape.csv and plots", args.out)
    return 0


def _predict(args) -> int:
    from .audio import load_audio
    from .checkpoint import load_checkpoint
    from .livelink import write_livelink_csv
    from .predict import predict_audio

    ck = load_checkpoint(args.checkpoint)
    track = predict_audio(ck, load_audio(args.audio))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_livelink_csv(track, args.out)
    log.info("wrote %s: %d frames at %g fps, %d shapes, from %s", args.out, track.frames, track.fps,
             len(track.names), "the bundled model" if args.checkpoint is None else args.checkpoint)
    return 0


def _export(args) -> int:
    import json

    from .checkpoint import load_checkpoint, save_checkpoint

    ck = load_checkpoint(args.checkpoint)
    metrics = dict(ck.metadata.get("metrics", {}))
    if args.evaluation:
        import pandas as pd

        table = pd.read_csv(args.evaluation)
        metrics["evaluation"] = json.loads(table.to_json(orient="records"))
    path = save_checkpoint(args.out, ck.network, ck.features, ck.normalizer, ck.shapes,
                           training=ck.metadata["training"], metrics=metrics, half=args.half)
    log.info("wrote %s (%.1f MB)", path, path.stat().st_size / 1e6)
    return 0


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

    sim = sub.add_parser("simulate-capture", help="simulate a Kinect-like vertex capture of a FACEGOOD take on the rig")
    data_opt(sim)
    sim.add_argument("--take", default="1114_2_01", help="FACEGOOD take (default: %(default)s)")
    sim.add_argument("--start", type=float, default=0.0, help="start in seconds (default: 0)")
    sim.add_argument("--seconds", type=float, help="length in seconds (default: to the end)")
    sim.add_argument("--shapes", default="paper22", help="shapes to drive: a set (paper22, facegood27) or a list")
    sim.add_argument("--rig", type=Path, help="FaceXModel folder or .gltf/.glb (default: ICT-FaceKit)")
    sim.add_argument("--seed", type=int, default=0, help="seed of every random draw (default: 0)")
    sim.add_argument("--out", type=Path, required=True, help="output folder (capture.npy, index_map.txt, truth.csv, ...)")
    sim.set_defaults(run=_simulate)

    fit = sub.add_parser("fit", help="fit blendshape weights to a vertex capture; write a Live Link Face CSV")
    data_opt(fit)
    fit.add_argument("capture", type=Path, help="vertex capture: .npy (frames, n, 3) or .csv (x0,y0,z0,x1,...)")
    fit.add_argument("--rig", type=Path, help="FaceXModel folder or .gltf/.glb (default: ICT-FaceKit)")
    fit.add_argument("--shapes", default="paper22", help="a set (paper22, facegood27, arkit52) or comma-separated "
                     "ARKit names (default: %(default)s)")
    fit.add_argument("--out", type=Path, required=True, help="output Live Link Face CSV")
    fit.add_argument("--fps", type=float, default=30.0, help="the capture's frame rate (default: %(default)s)")
    fit.add_argument("--index-map", type=Path, help="rig vertex of each capture vertex (.npy/.txt/.csv/.json); "
                     "not needed when the capture has all of the rig's vertices")
    fit.add_argument("--method", default="exact", choices=["exact", "tnc", "lbfgsb", "slsqp"],
                     help="solver (default: exact; the others are the paper's scipy baselines)")
    fit.add_argument("--no-filter", action="store_true", help="skip the adaptive moving-average filter")
    fit.add_argument("--k", type=int, default=5, help="filter length k in frames (default: %(default)s)")
    fit.add_argument("--h", type=float, default=0.01, help="filter H per capture unit (default: %(default)s)")
    fit.add_argument("--no-align", action="store_true", help="skip removing rigid head motion")
    fit.add_argument("--missing", default="interpolate", choices=["interpolate", "hold"],
                     help="how untracked (NaN) vertices are filled (default: %(default)s)")
    fit.add_argument("--damping", type=float, default=0.0, help="L2 damping weight (default: 0)")
    fit.add_argument("--smoothness", type=float, default=0.0, help="temporal smoothness weight (default: 0)")
    fit.add_argument("--symmetry", type=float, default=0.0, help="left/right symmetry weight (default: 0)")
    fit.add_argument("--truth", type=Path, help="Live Link Face CSV of the true weights, to report the error")
    fit.add_argument("--figure", type=Path, help="write a Fig. 8-style PNG (captured, fitted, error heat map)")
    fit.add_argument("--figure-frame", type=int, help="frame for the figure (default: the most expressive)")
    fit.set_defaults(run=_fit)

    tr = sub.add_parser("train", help="train the audio-to-face model from a TOML configuration")
    data_opt(tr)
    tr.add_argument("--config", type=Path, required=True, help="training configuration (see configs/bundled.toml)")
    tr.add_argument("--out", type=Path, required=True, help="output folder (model.pt/.json, metrics.jsonl, state.pt)")
    tr.add_argument("--resume", action="store_true", help="continue the run in --out from its last epoch")
    tr.add_argument("--seed", type=int, help="override the configuration's seed")
    tr.add_argument("--max-epochs", type=int, help="override the configuration's max_epochs")
    tr.add_argument("--max-minutes", type=float, help="override the configuration's time budget")
    tr.set_defaults(run=_train)

    ev = sub.add_parser("evaluate", help="score a checkpoint and two baselines on FACEGOOD takes")
    data_opt(ev)
    ev.add_argument("checkpoint", type=Path, help="NAME.pt (with NAME.json beside it)")
    ev.add_argument("--takes", nargs="+", default=["1114_2_05"], help="takes to score (default: %(default)s)")
    ev.add_argument("--train-takes", nargs="+", help="training takes for the baselines (default: the checkpoint's)")
    ev.add_argument("--out", type=Path, required=True, help="output folder (summary.csv, per_shape.csv, plots)")
    ev.set_defaults(run=_evaluate)

    pr = sub.add_parser("predict", help="predict a face track from speech (Live Link Face CSV)")
    pr.add_argument("audio", type=Path, help="speech: WAV, FLAC or OGG, any sample rate")
    pr.add_argument("--out", type=Path, required=True, help="output Live Link Face CSV, one row per video frame")
    pr.add_argument("--checkpoint", type=Path, help="NAME.pt (default: the bundled model)")
    pr.set_defaults(run=_predict)

    ex = sub.add_parser("export", help="copy a checkpoint, e.g. to half precision for bundling")
    ex.add_argument("checkpoint", type=Path)
    ex.add_argument("--out", type=Path, required=True)
    ex.add_argument("--half", action="store_true", help="store float16 tensors")
    ex.add_argument("--evaluation", type=Path, help="an evaluate summary.csv to record in the metadata")
    ex.set_defaults(run=_export)
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.run(args)
    except (OSError, ValueError, KeyError) as exc:  # CheckpointError, CaptureError, ... are ValueErrors
        log.error("%s", exc.args[0] if isinstance(exc, KeyError) and exc.args else exc)
        return 1


if __name__ == "__main__":
    sys.exit(main())
