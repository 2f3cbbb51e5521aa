"""``python -m study_app BUNDLE_DIR``: run a participant session on a blinded bundle."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from conventions import cli
from conventions.errors import InputError

log = logging.getLogger("study_app")


def _simulate(args, manifest, logs: Path) -> int:
    from tqdm import tqdm

    from study_app.desktop.simulated import run_session
    from study_app.protocol.input_plan import completed_session, read_input_plan
    from study_app.protocol.log import check_participant

    codes = [check_participant(c) for c in args.simulate]
    plans = {c: read_input_plan(args.plans / f"{c}.json") for c in codes} if args.plans else {}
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
    from stimuli.bundle.manifest import read_manifest, verify_bundle

    manifest = read_manifest(args.bundle)
    verify_bundle(manifest)  # every clip's SHA-256, before anything is shown
    from PyQt6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    logs = args.logs or args.bundle.resolve().parent / "logs"
    if args.simulate:
        return _simulate(args, manifest, logs)
    from study_app.desktop.app import StudyWindow

    window = StudyWindow(manifest, logs, fullscreen=args.fullscreen, require_audio=not args.without_audio)
    if not args.fullscreen:
        window.resize(1280, 800)
        window.show()
    return app.exec()


def parser() -> argparse.ArgumentParser:
    p = cli.parser("python -m study_app", "Run a participant session on a blinded stimulus bundle; every event is "
                   "logged to LOGS as it happens.", epilog="Online sessions: python -m study_app serve|links|"
                   "simulate-online --help (participants in a browser; docs/guide-operator.md).")
    p.add_argument("bundle", metavar="BUNDLE_DIR", type=Path, help="folder with the bundle's manifest.json and videos")
    p.add_argument("--logs", type=Path, help="folder for session logs (default: BUNDLE_DIR/../logs)")
    p.add_argument("--fullscreen", action="store_true", help="full-screen window")
    p.add_argument("--without-audio", action="store_true", help="run without an audio output device (tests and "
                   "demos only: a speech study must be heard; each session's log records it)")
    p.add_argument("--simulate", metavar="CODE", nargs="+", help="run sessions of simulated input (headless with "
                   "QT_QPA_PLATFORM=offscreen) for these participant codes, one after another, write their logs "
                   "and exit")
    p.add_argument("--plans", type=Path, metavar="DIR", help="with --simulate: input plans DIR/<CODE>.json (format: "
                   "study_app/desktop/simulated.py; python -m analysis simulate --plans writes them)")
    p.add_argument("--rate", type=float, default=1.0, help="with --simulate: playback rate (default 1: real time)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated input without a plan (default: 0)")
    p.add_argument("--screenshots", type=Path, metavar="DIR", help="with --simulate: save a PNG of every screen")
    p.set_defaults(run=_run)
    return p


def _serve(args) -> int:
    import re
    from dataclasses import replace

    from study_app.online.server import ID_FORMATS, serve
    from study_app.online.sessions import OnlineSettings

    pattern = ID_FORMATS.get(args.id_format, args.id_format)
    if pattern is not None:
        if not args.external_ids:
            raise InputError("--id-format applies to --external-ids only")
        try:
            re.compile(pattern)
        except re.error as exc:
            raise InputError(f"--id-format {args.id_format!r}: not a regular expression ({exc})") from None
    settings = replace(OnlineSettings(), max_interrupted=args.max_interrupted)
    serve(args.bundle, args.logs, host=args.host, port=args.port, external_ids=args.external_ids,
          completion_code=args.completion_code, return_url=args.return_url, id_pattern=pattern, settings=settings)
    return 0


def _links(args) -> int:
    import csv

    from conventions.files import atomic_path
    from study_app.online.participants import ParticipantStore

    if args.out.exists():
        raise InputError(f"{args.out}: exists; links are written once (choose another file)")
    pairs = ParticipantStore.in_logs(args.logs).new_tokens(args.n)
    base = args.base_url.rstrip("/")
    with atomic_path(args.out, mode=0o600) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["participant", "link"])
        w.writerows((code, f"{base}/s/{token}") for token, code in pairs)
    log.info("%d links written to %s (participants %s-%s); keep the file private: each link is a password",
             len(pairs), args.out, pairs[0][1], pairs[-1][1])
    return 0


def _simulate_online(args) -> int:
    from study_app.online.browser import simulate_online

    plans = sorted(args.plans.glob("*.json"))[: args.n]
    if not plans:
        raise InputError(f"{args.plans}: no input plans (*.json; python -m analysis simulate --plans writes them)")
    codes = simulate_online(args.bundle, args.logs, plans)
    log.info("%d simulated browser sessions in %s (%s)", len(codes), args.logs, ", ".join(codes))
    return 0


def online_parser() -> argparse.ArgumentParser:
    from study_app.online.sessions import OnlineSettings

    p = cli.parser("python -m study_app", "Online sessions: serve a bundle to participants' browsers, or write "
                   "participant links.")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("serve", help="serve the participant page, the clips and the session API")
    s.add_argument("bundle", metavar="BUNDLE_DIR", type=Path, help="folder with the bundle's manifest.json and videos")
    s.add_argument("--logs", type=Path, required=True, help="folder for session logs (and LOGS/online: the "
                   "participant store)")
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (default: 127.0.0.1; put a reverse "
                   "proxy with TLS in front, docs/guide-operator.md)")
    s.add_argument("--port", type=int, default=8000, help="port (default: 8000)")
    s.add_argument("--external-ids", action="store_true", help="also accept /p?pid=ID links with a platform's "
                   "participant id")
    s.add_argument("--id-format", metavar="FORMAT", help="with --external-ids: the form a platform's ids have, "
                   "'prolific' (24 hexadecimal digits), 'mturk', or a regular expression matched in full; other ids "
                   "are refused")
    s.add_argument("--max-interrupted", type=int, default=OnlineSettings().max_interrupted, metavar="N",
                   help="first viewings a session may have cut short (closed tab, lost connection, refused as not "
                        "watched) and still be given the completion code (default %(default)d)")
    s.add_argument("--completion-code", help="the code shown at the end (default: one per participant)")
    s.add_argument("--return-url", help="where the end screen sends the participant back ({code}: the code)")
    s.set_defaults(run=_serve)
    k = sub.add_parser("links", help="write participant links with unguessable tokens")
    k.add_argument("--logs", type=Path, required=True, help="the logs folder the server will use")
    k.add_argument("--n", type=int, required=True, help="how many links")
    k.add_argument("--base-url", default="http://127.0.0.1:8000", help="the server's public address")
    k.add_argument("--out", type=Path, default=Path("links.csv"), help="CSV to write (default: links.csv)")
    k.set_defaults(run=_links)
    m = sub.add_parser("simulate-online", help="simulated participants in headless Chromium (real server, page "
                       "and key events), following input plans; for the demo and tests")
    m.add_argument("bundle", metavar="BUNDLE_DIR", type=Path)
    m.add_argument("--logs", type=Path, required=True)
    m.add_argument("--plans", type=Path, required=True, help="folder of input plans (python -m analysis simulate "
                   "--plans), given to new links in name order")
    m.add_argument("--n", type=int, default=2, help="how many sessions (default: 2)")
    m.set_defaults(run=_simulate_online)
    return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    first = next((a for a in argv if not a.startswith("-")), None)
    if first in ("serve", "links", "simulate-online"):
        return cli.main(online_parser(), argv, "study_app")
    return cli.main(parser(), argv, "study_app")


if __name__ == "__main__":
    sys.exit(main())
