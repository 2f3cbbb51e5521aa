"""``python -m study_app BUNDLE_DIR``: run a participant session on a blinded bundle."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

log = logging.getLogger("study_app")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m study_app", description="Run a participant session on a "
                                "blinded stimulus bundle; every event is logged to LOGS as it happens.")
    p.add_argument("bundle", metavar="BUNDLE_DIR", type=Path, help="folder with the bundle's manifest.json and videos")
    p.add_argument("--logs", type=Path, help="folder for session logs (default: BUNDLE_DIR/../logs)")
    p.add_argument("--fullscreen", action="store_true", help="full-screen window")
    p.add_argument("--simulate", metavar="CODE", help="run one session of simulated input (headless with "
                   "QT_QPA_PLATFORM=offscreen) for participant CODE, write its log and exit")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated input (default: 0)")
    p.add_argument("--screenshots", type=Path, metavar="DIR", help="with --simulate: save a PNG of every screen")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    from stimuli.bundle import BundleError, read_manifest, verify_bundle

    try:
        manifest = read_manifest(args.bundle)
        verify_bundle(manifest)  # every clip's SHA-256, before anything is shown
    except BundleError as exc:
        log.error("%s", exc)
        return 1
    from PyQt6.QtWidgets import QApplication

    from .app import StudyWindow

    app = QApplication(sys.argv[:1])
    logs = args.logs or args.bundle.resolve().parent / "logs"
    if args.simulate:
        from .simulate import run_session

        path = run_session(manifest, logs, args.simulate, seed=args.seed, screenshots=args.screenshots)
        log.info("simulated session written to %s", path)
        return 0
    window = StudyWindow(manifest, logs, fullscreen=args.fullscreen)
    if not args.fullscreen:
        window.resize(1280, 800)
        window.show()
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())
