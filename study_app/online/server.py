"""The online sessions' HTTP server (``python -m study_app serve``), on aiohttp: an asyncio HTTP
server that is well kept, serves files with HTTP range requests (browsers seek in a video with
them), bounds request bodies, and brings the client the load test uses. The session logic is
:mod:`study_app.online.sessions`; this module is routes, limits and headers only.

Routes (every one but the page's static files needs the participant's token)::

    GET  /s/{token}                  the participant page
    GET  /p?pid=ID                   an external (platform) id: redirects to the page (--external-ids)
    GET  /static/{file}              the page's scripts and style (a fixed list of files, STATIC)
    GET  /sound/check.wav            the audio check's tone
    POST /api/start                  {token, environment} -> the steps left, clips, texts
    POST /api/events                 {token, start, events: [...]} -> {ack, ...}
    GET  /clip/{token}/{id}.mp4      a clip of the participant's own plan (range requests)

Limits: request bodies up to 64 KiB of strict JSON (no NaN or infinities, at most 8 levels
deep); per token at most 20 requests per second (a burst of 40), per address 50 (burst 100) for
requests without a valid token; per address a few new external ids an hour
(:class:`~study_app.online.sessions.OnlineSettings`); replies 400, 413 and 429. Every refusal is a JSON
``{error, rule}`` naming the rule broken. Pages and replies carry a Content-Security-Policy that
allows only this server, no caching of the API, and no referrer (the token is in the page's
address). Clips are served with ``Cache-Control: no-cache``, so that a browser asks the server
each time it plays one (a 304 when it has it already): the server knows which clips were
fetched.

The participant's address is the connection's peer, or, when the peer is this machine (a
reverse proxy in front, as docs/guide-operator.md sets it up), the last address of its
``X-Forwarded-For``; it is used for the limits and stored only as a salted hash.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import io
import logging
import math
import secrets
import time
import wave
from importlib.resources import files
from pathlib import Path

from conventions import strictjson
from conventions.errors import InputError
from study_app.online.participants import AccessError
from study_app.online.sessions import OnlineSettings, OnlineStudy, SessionError
from study_app.protocol.paradigms import PLUGINS

log = logging.getLogger("study_app.online.server")

MAX_BODY = 64 * 1024
MAX_DEPTH = 8  # nesting levels of a request body (the deepest the page sends is 5)
#: the page's files: its script, style, shared screens and each registered judged type's screen
#: module (web/paradigms/<type>.js, loaded by the page by the type's name)
STATIC = {"study.js": "text/javascript", "timeline.js": "text/javascript", "style.css": "text/css",
          "screens/trial.js": "text/javascript",
          **{f"paradigms/{name}.js": "text/javascript" for name in PLUGINS}}
HEADERS = {"Content-Security-Policy": "default-src 'self'; media-src 'self'; img-src 'self' data:; "
                                      "object-src 'none'; base-uri 'none'; frame-ancestors 'none'",
           "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer", "X-Frame-Options": "DENY"}


class RateLimit:
    """A token bucket per key: ``rate`` requests per second, bursts of ``burst``."""

    def __init__(self, rate: float, burst: float):
        self.rate, self.burst = rate, burst
        self.buckets: dict[str, tuple[float, float]] = {}

    def allow(self, key: str) -> bool:
        now = time.monotonic()
        level, last = self.buckets.get(key, (self.burst, now))
        level = min(self.burst, level + (now - last) * self.rate)
        if len(self.buckets) > 100_000:  # forget idle keys rather than grow without bound
            self.buckets.clear()
        if level < 1:
            self.buckets[key] = (level, now)
            return False
        self.buckets[key] = (level - 1, now)
        return True


def check_tone(seconds: float = 0.6, hz: float = 660.0, rate: int = 16000) -> bytes:
    """A WAV tone with 20 ms fades: the page's audio check."""
    n = int(seconds * rate)
    frames = bytearray()
    for i in range(n):
        fade = min(1.0, i / (0.02 * rate), (n - i) / (0.02 * rate))
        frames += int(0.3 * 32767 * fade * math.sin(2 * math.pi * hz * i / rate)).to_bytes(2, "little", signed=True)
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(bytes(frames))
    return buf.getvalue()


def client_address(request) -> str:
    """The participant's address (module docstring)."""
    import ipaddress

    peer = request.remote or "?"
    try:
        local = ipaddress.ip_address(peer).is_loopback
    except ValueError:
        local = False
    forwarded = request.headers.get("X-Forwarded-For", "")
    if local and forwarded:
        return forwarded.split(",")[-1].strip()[:100] or peer
    return peer


def make_app(study: OnlineStudy, *, external_ids: bool = False, return_url: str | None = None,
             id_pattern: str | None = None, token_rate: tuple[float, float] = (20.0, 40.0),
             address_rate: tuple[float, float] = (50.0, 100.0)):
    """The aiohttp application serving ``study``; ``id_pattern``: with ``external_ids``, the form a
    platform's id must have (a regular expression matched in full)."""
    from aiohttp import web

    site = _Site(study, external_ids, return_url, id_pattern, token_rate, address_rate)

    @web.middleware
    async def errors(request, handler):
        try:
            return await handler(request)
        except AccessError as exc:
            return site.refuse(403, str(exc), "access")
        except SessionError as exc:
            return site.refuse(exc.status, str(exc), exc.rule, **exc.extra)
        except InputError as exc:  # e.g. the participant store cannot be read: the operator's to mend
            log.error("%s %s: %s", request.method, request.path, exc)
            return site.refuse(409, "the study server cannot take this request now; please contact the "
                               "experimenter", "server")

    app = web.Application(client_max_size=MAX_BODY, middlewares=[errors])
    app.add_routes([web.get("/s/{token}", site.participant_page), web.get("/p", site.external),
                    web.get(r"/static/{name:[a-z_]+(?:/[a-z_]+)?\.[a-z]+}", site.static),
                    web.get("/sound/check.wav", site.sound),
                    web.get("/favicon.ico", site.no_icon),
                    web.post("/api/start", site.start), web.post("/api/events", site.events),
                    web.get("/clip/{token}/{clip}.mp4", site.clip)])

    async def cleanup(_app):
        await asyncio.get_running_loop().run_in_executor(site.pool, study.close)
        site.pool.shutdown(wait=True)

    app.on_cleanup.append(cleanup)
    return app


class _Site:
    """The request handlers of one study (:func:`make_app`'s routes) and what they share: the
    page and static files, the rate limits, the worker threads for session work."""

    def __init__(self, study: OnlineStudy, external_ids: bool, return_url, id_pattern, token_rate, address_rate):
        # session work (each record fsync-ed) runs in threads, so that one slow disk write does not
        # hold up other participants' requests; enough of them for the writes to overlap
        from concurrent.futures import ThreadPoolExecutor

        web_files = files("study_app.online") / "web"
        self.study, self.external_ids, self.return_url, self.id_pattern = study, external_ids, return_url, id_pattern
        self.page = (web_files / "index.html").read_text(encoding="utf-8")
        self.statics = {name: web_files.joinpath(*name.split("/")).read_bytes() for name in STATIC}
        self.tone = check_tone()
        self.per_token, self.per_address = RateLimit(*token_rate), RateLimit(*address_rate)
        self.new_ids = RateLimit(study.settings.new_ids_per_hour / 3600.0, study.settings.new_ids_burst)
        self.pool = ThreadPoolExecutor(max_workers=32, thread_name_prefix="session")
        self.ext_secret = server_secret(study.logs) if external_ids else b""

    @staticmethod
    def reply(doc, status=200):
        from aiohttp import web

        return web.json_response(doc, status=status, headers=HEADERS | {"Cache-Control": "no-store"})

    def refuse(self, status: int, message: str, rule: str, **extra):
        return self.reply({"error": message, "rule": rule, **extra}, status)

    @staticmethod
    def too_many(what: str = "too many requests"):
        return SessionError(what, status=429, rule="rate")

    def code_of(self, token, request) -> str:
        try:
            code = self.study.store.code_for_token(token)
        except AccessError:
            if not self.per_address.allow(client_address(request)):
                raise self.too_many() from None
            raise
        if not self.per_token.allow(code):
            raise self.too_many()
        return code

    @staticmethod
    async def body(request) -> dict:
        raw = await request.read()
        try:
            doc = strictjson.loads(raw, max_depth=MAX_DEPTH)
        except strictjson.StrictJSONError as exc:
            raise SessionError(f"the request body must be strict JSON: {exc}", rule="json") from None
        if not isinstance(doc, dict):
            raise SessionError("the request body must be a JSON object", rule="json")
        return doc

    def with_return(self, out: dict) -> dict:
        if self.return_url and out.get("completion"):
            return out | {"return_url": self.return_url.replace("{code}", out["completion"])}
        return out

    async def participant_page(self, request):
        from aiohttp import web

        self.code_of(request.match_info["token"], request)
        return web.Response(text=self.page, content_type="text/html", headers=HEADERS | {"Cache-Control": "no-store"})

    async def external(self, request):
        from aiohttp import web

        if not self.external_ids:
            return self.refuse(404, "this study takes part by personal links only", "access")
        pid = request.query.get("pid", "")
        if not self.study.store.knows_external(pid) and not self.new_ids.allow(client_address(request)):
            raise self.too_many("too many new participant ids from this address; try again later")
        code = self.study.store.code_for_external(pid, self.id_pattern)
        token = _external_token(self.ext_secret, pid)
        self.study.store.register_token(token, code)
        raise web.HTTPFound(f"/s/{token}", headers=HEADERS)

    async def static(self, request):
        from aiohttp import web

        name = request.match_info["name"]
        if name not in STATIC:  # a fixed list: no path from the request reaches the file system
            return self.refuse(404, "no such file", "path")
        return web.Response(body=self.statics[name], content_type=STATIC[name], headers=HEADERS)

    async def no_icon(self, request):
        from aiohttp import web

        return web.Response(status=204, headers=HEADERS)

    async def sound(self, request):
        from aiohttp import web

        return web.Response(body=self.tone, content_type="audio/wav", headers=HEADERS)

    async def start(self, request):
        doc = await self.body(request)
        code = self.code_of(doc.get("token"), request)
        env = doc.get("environment")
        if not (isinstance(env, dict) and env.get("audio_confirmed") is True):
            raise SessionError("the audio check must be passed before the session starts", rule="audio")
        out = await asyncio.get_running_loop().run_in_executor(self.pool, self.study.start, code, env,
                                                               client_address(request))
        return self.reply(self.with_return(out) if out.get("done") else out)

    async def events(self, request):
        doc = await self.body(request)
        code = self.code_of(doc.get("token"), request)
        out = await asyncio.get_running_loop().run_in_executor(self.pool, self.study.events, code, doc.get("start"),
                                                               doc.get("events"), doc.get("page"))
        return self.reply(self.with_return(out))

    async def clip(self, request):
        from aiohttp import web

        code = self.code_of(request.match_info["token"], request)
        cid = request.match_info["clip"]
        if not self.study.serve_clip(code, cid):
            return self.refuse(404, "no such clip in this session now (a clip is served when its viewing comes)",
                               "clip")
        path = self.study.manifest.path(self.study.manifest.stimulus(cid))
        return web.FileResponse(path, headers=HEADERS | {"Cache-Control": "private, no-cache"})


def server_secret(logs: Path) -> bytes:
    """The server's secret (``LOGS/online/secret``, owner-only; it stays with the operator, never
    with the logs handed to the analyst), kept across restarts: external-id links are derived
    from it, so that a participant's link stays the same, and so are the address hashes, so that
    they compare across restarts."""
    import os

    from conventions.files import private_dir

    path = private_dir(Path(logs) / "online") / "secret"
    if not path.exists():
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_hex(32))
    return bytes.fromhex(path.read_text().strip())


def _external_token(secret: bytes, pid: str) -> str:
    import base64

    digest = hmac.new(secret, b"external:" + pid.encode(), hashlib.sha256).digest()[:18]
    return base64.urlsafe_b64encode(digest).decode().rstrip("=")


#: Forms of platforms' participant ids (``--id-format``).
ID_FORMATS = {"prolific": "[0-9a-f]{24}", "mturk": "A[A-Z0-9]{11,20}"}


def serve(bundle: Path, logs: Path, *, host: str = "127.0.0.1", port: int = 8000, external_ids: bool = False,
          completion_code: str | None = None, return_url: str | None = None, id_pattern: str | None = None,
          settings: OnlineSettings = OnlineSettings()) -> None:
    """Verify the bundle, then serve it until interrupted."""
    from aiohttp import web

    from stimuli.bundle.manifest import read_manifest, verify_bundle

    manifest = read_manifest(bundle)
    verify_bundle(manifest)  # every clip's SHA-256, as the desktop app does, before anything is served
    secret = server_secret(logs)
    study = OnlineStudy(manifest, logs, completion_code=completion_code, settings=settings,
                        address_secret=hashlib.sha256(b"address-hash:" + secret).digest())
    log.info("serving %s (%d clips, %d groups) on http://%s:%d/ ; logs in %s", bundle, len(manifest.stimuli),
             len(manifest.groups), host, port, logs)
    web.run_app(make_app(study, external_ids=external_ids, return_url=return_url, id_pattern=id_pattern), host=host,
                port=port, print=None, access_log=None)


def free_port() -> int:
    """A free TCP port on 127.0.0.1."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServerProcess:
    """``python -m study_app serve BUNDLE --logs LOGS`` in a child process on 127.0.0.1 (a free
    port unless given), for the tests, the benchmarks and the simulated browser participants.
    :meth:`kill` ends it as a crash would (SIGKILL); :meth:`start` again serves the same logs."""

    def __init__(self, bundle, logs, port: int | None = None, options=()):
        """``options``: more options of ``serve`` (e.g. ``["--external-ids"]``)."""
        import sys

        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.args = [sys.executable, "-m", "study_app", "serve", str(bundle), "--logs", str(logs),
                     "--port", str(self.port), *options]
        self.proc = None

    def start(self, timeout_s: float = 60.0) -> ServerProcess:
        """Start it and wait until it answers."""
        import subprocess
        import urllib.request

        self.proc = subprocess.Popen(self.args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                urllib.request.urlopen(self.url + "/favicon.ico", timeout=1)
                return self
            except OSError:
                if self.proc.poll() is not None:
                    raise RuntimeError(f"the server exited with status {self.proc.returncode}") from None
                time.sleep(0.1)
        self.stop()
        raise TimeoutError(f"{self.url} did not answer within {timeout_s:g} s")

    def kill(self) -> None:
        import signal

        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait()

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
