"""``python -m study_app BUNDLE_DIR``: run a participant session on a blinded bundle."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from conventions import cli

log = logging.getLogger("study_app")


def _simulate(args, manifest, logs: Path) -> int:
    from tqdm import tqdm

    from .log import check_participant
    from .simulate import completed_session, read_plan, run_session

    codes = [check_participant(c) for c in args.simulate]
    plans = {c: read_plan(args.plans / f"{c}.json") for c in codes} if args.plans else {}
    for code in tqdm(codes, desc="simulated sessions", unit="session", disable=len(codes) < 2):
        done = completed_session(logs, code, 1, manifest.stimulus_set)
        if done is not None:  # a simulation is not resumed: its completed session is kept as it is
            log.info("%s: session 1 already completed on this bundle (%s); skipped", code, done)
            continue
        path = run_session(manifest, logs, code, seed=args.seed, plan=plans.get(code), rate=args.rate,
                           screenshots=args.screenshots)
        log.info("simulated session written to %s", path)
    return 0


def _run(args) -> int:
    from stimuli.bundle import read_manifest, verify_bundle

    manifest = read_manifest(args.bundle)
    verify_bundle(manifest)  # every clip's SHA-256, before anything is shown
    from PyQt6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    logs = args.logs or args.bundle.resolve().parent / "logs"
    if args.simulate:
        return _simulate(args, manifest, logs)
    from .app import StudyWindow

    window = StudyWindow(manifest, logs, fullscreen=args.fullscreen, require_audio=not args.without_audio)
    if not args.fullscreen:
        window.resize(1280, 800)
        window.show()
    return app.exec()


def parser() -> argparse.ArgumentParser:
    p = cli.parser("python -m study_app", "Run a participant session on a blinded stimulus bundle; every event is "
                   "logged to LOGS as it happens.")
    p.add_argument("bundle", metavar="BUNDLE_DIR", type=Path, help="folder with the bundle's manifest.json and videos")
    p.add_argument("--logs", type=Path, help="folder for session logs (default: BUNDLE_DIR/../logs)")
    p.add_argument("--fullscreen", action="store_true", help="full-screen window")
    p.add_argument("--without-audio", action="store_true", help="run without an audio output device (tests and "
                   "demos only: a speech study must be heard; each session's log records it)")
    p.add_argument("--simulate", metavar="CODE", nargs="+", help="run sessions of simulated input (headless with "
                   "QT_QPA_PLATFORM=offscreen) for these participant codes, one after another, write their logs "
                   "and exit")
    p.add_argument("--plans", type=Path, metavar="DIR", help="with --simulate: input plans DIR/<CODE>.json (format: "
                   "study_app/simulate.py; python -m analysis simulate --plans writes them)")
    p.add_argument("--rate", type=float, default=1.0, help="with --simulate: playback rate (default 1: real time)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated input without a plan (default: 0)")
    p.add_argument("--screenshots", type=Path, metavar="DIR", help="with --simulate: save a PNG of every screen")
    p.set_defaults(run=_run)
    return p


def main(argv=None) -> int:
    return cli.main(parser(), argv, "study_app")


if __name__ == "__main__":
    sys.exit(main())
