"""The online sessions' HTTP server (``python -m study_app serve``), on aiohttp: an asyncio HTTP
server that is well kept, serves files with HTTP range requests (browsers seek in a video with
them), bounds request bodies, and brings the client the load test uses. The session logic is
:mod:`study_app.online`; this module is routes, limits and headers only.

Routes (every one but the page's static files needs the participant's token)::

    GET  /s/{token}                  the participant page
    GET  /p?pid=ID                   an external (platform) id: redirects to the page (--external-ids)
    GET  /static/{file}              the page's script and style (a fixed list of files)
    GET  /sound/check.wav            the audio check's tone
    POST /api/start                  {token, environment} -> the steps left, clips, texts
    POST /api/events                 {token, start, events: [...]} -> {ack, ...}
    GET  /clip/{token}/{id}.mp4      a clip of the participant's own plan (range requests)

Limits: request bodies up to 64 KiB; per token at most 20 requests per second (a burst of 40),
per address 50 (burst 100) for requests without a valid token; replies 413 and 429. Pages and
replies carry a Content-Security-Policy that allows only this server, no caching of the API,
and no referrer (the token is in the page's address).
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

from .online import OnlineStudy, SessionError
from .participants import AccessError

log = logging.getLogger("study_app.server")

MAX_BODY = 64 * 1024
STATIC = {"study.js": "text/javascript", "timeline.js": "text/javascript", "style.css": "text/css"}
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


def make_app(study: OnlineStudy, *, external_ids: bool = False, return_url: str | None = None,
             token_rate: tuple[float, float] = (20.0, 40.0), address_rate: tuple[float, float] = (50.0, 100.0)):
    """The aiohttp application serving ``study``."""
    from aiohttp import web

    web_files = files("study_app") / "web"
    page = (web_files / "index.html").read_text(encoding="utf-8")
    statics = {name: (web_files / name).read_bytes() for name in STATIC}
    tone = check_tone()
    per_token, per_address = RateLimit(*token_rate), RateLimit(*address_rate)
    # session work (each record fsync-ed) runs in threads, so that one slow disk write does not
    # hold up other participants' requests; enough of them for the writes to overlap
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(max_workers=32, thread_name_prefix="session")
    ext_secret = _external_secret(study.logs) if external_ids else b""

    def reply(doc, status=200):
        return web.json_response(doc, status=status, headers=HEADERS | {"Cache-Control": "no-store"})

    def refuse(status: int, message: str, **extra):
        return reply({"error": message, **extra}, status)

    def code_of(token, request) -> str:
        try:
            code = study.store.code_for_token(token)
        except AccessError:
            if not per_address.allow(request.remote or "?"):
                raise web.HTTPTooManyRequests(text="too many requests", headers=HEADERS) from None
            raise
        if not per_token.allow(code):
            raise web.HTTPTooManyRequests(text="too many requests", headers=HEADERS)
        return code

    @web.middleware
    async def errors(request, handler):
        try:
            return await handler(request)
        except AccessError as exc:
            return refuse(403, str(exc))
        except SessionError as exc:
            return refuse(exc.status, str(exc), **exc.extra)

    async def body(request) -> dict:
        try:
            doc = await request.json()
        except ValueError:
            raise SessionError("the request body must be JSON") from None
        if not isinstance(doc, dict):
            raise SessionError("the request body must be a JSON object")
        return doc

    async def participant_page(request):
        code_of(request.match_info["token"], request)
        return web.Response(text=page, content_type="text/html", headers=HEADERS | {"Cache-Control": "no-store"})

    async def external(request):
        if not external_ids:
            return refuse(404, "this study takes part by personal links only")
        pid = request.query.get("pid", "")
        code = study.store.code_for_external(pid)
        token = _external_token(ext_secret, pid)
        study.store.register_token(token, code)
        raise web.HTTPFound(f"/s/{token}", headers=HEADERS)

    async def static(request):
        name = request.match_info["name"]
        if name not in STATIC:  # a fixed list: no path from the request reaches the file system
            return refuse(404, "no such file")
        return web.Response(body=statics[name], content_type=STATIC[name], headers=HEADERS)

    async def no_icon(request):
        return web.Response(status=204, headers=HEADERS)

    async def sound(request):
        return web.Response(body=tone, content_type="audio/wav", headers=HEADERS)

    async def start(request):
        doc = await body(request)
        code = code_of(doc.get("token"), request)
        env = doc.get("environment")
        if not (isinstance(env, dict) and env.get("audio_confirmed") is True):
            raise SessionError("the audio check must be passed before the session starts")
        out = await asyncio.get_running_loop().run_in_executor(pool, study.start, code, env)
        if out.get("done") and return_url:
            out["return_url"] = return_url.replace("{code}", out["completion"])
        return reply(out)

    async def events(request):
        doc = await body(request)
        code = code_of(doc.get("token"), request)
        out = await asyncio.get_running_loop().run_in_executor(pool, study.events, code, doc.get("start"),
                                                               doc.get("events"))
        if "completion" in out and return_url:
            out["return_url"] = return_url.replace("{code}", out["completion"])
        return reply(out)

    async def clip(request):
        code = code_of(request.match_info["token"], request)
        cid = request.match_info["clip"]
        if not study.may_fetch(code, cid):
            return refuse(404, "no such clip in this session")
        path = study.manifest.path(study.manifest.stimulus(cid))
        return web.FileResponse(path, headers=HEADERS | {"Cache-Control": "private, max-age=3600"})

    app = web.Application(client_max_size=MAX_BODY, middlewares=[errors])
    app.add_routes([web.get("/s/{token}", participant_page), web.get("/p", external),
                    web.get("/static/{name}", static), web.get("/sound/check.wav", sound),
                    web.get("/favicon.ico", no_icon),
                    web.post("/api/start", start), web.post("/api/events", events),
                    web.get("/clip/{token}/{clip}.mp4", clip)])
    async def cleanup(_app):
        await asyncio.get_running_loop().run_in_executor(pool, study.close)
        pool.shutdown(wait=True)

    app.on_cleanup.append(cleanup)
    return app


def _external_secret(logs: Path) -> bytes:
    """The server's secret for external-id links (``LOGS/online/secret``, owner-only), kept across
    restarts so that a participant's link stays the same."""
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


def serve(bundle: Path, logs: Path, *, host: str = "127.0.0.1", port: int = 8000, external_ids: bool = False,
          completion_code: str | None = None, return_url: str | None = None) -> None:
    """Verify the bundle, then serve it until interrupted."""
    from aiohttp import web

    from stimuli.bundle import read_manifest, verify_bundle

    manifest = read_manifest(bundle)
    verify_bundle(manifest)  # every clip's SHA-256, as the desktop app does, before anything is served
    study = OnlineStudy(manifest, logs, completion_code=completion_code)
    log.info("serving %s (%d clips, %d groups) on http://%s:%d/ ; logs in %s", bundle, len(manifest.stimuli),
             len(manifest.groups), host, port, logs)
    web.run_app(make_app(study, external_ids=external_ids, return_url=return_url), host=host, port=port,
                print=None, access_log=None)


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

    def __init__(self, bundle, logs, port: int | None = None):
        import sys

        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.args = [sys.executable, "-m", "study_app", "serve", str(bundle), "--logs", str(logs),
                     "--port", str(self.port)]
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
