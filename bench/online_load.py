"""Benchmark: the online server under many concurrent sessions. The real server
(``python -m study_app serve``, its own process on 127.0.0.1) serves the tiny real study
(tests/tiny_study.py, built first, or ``--out`` of an earlier build); N simulated participants
(aiohttp clients in this process) each start a session and post its events as the page does:
every clip downloaded when its viewing comes, each first viewing in real time (its marks at
their media times, its end when the clip has played: the server refuses anything sooner), the
other steps at a compressed rhythm (a batch every 50-400 ms); every fifth participant also
resends a burst of events already sent, as a page does after a lost reply; all starting at once
or within ``--arrival`` seconds. Baseline: one participant
alone on the same server, in the same run. Then every log is read (hash chain included) and
counted against what was acknowledged, and the logs are scored by the analysis.
Prints p50/p99 request latency, events per second and the server's peak memory.

    .venv/bin/python -m bench.online_load [--participants 200] [--out DIR]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import platform
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


async def participant(session, url: str, token: str, plan: dict, rng: random.Random, latencies: list,
                      burst: bool, arrival_s: float = 0.0) -> int:
    """One session through the API (as study_app/online/web/study.js posts it), starting at a uniform
    random moment of the first ``arrival_s`` seconds; returns the events acknowledged."""
    await asyncio.sleep(rng.uniform(0, arrival_s))
    async def post(path, doc):
        t = time.perf_counter()
        async with session.post(url + path, json={"token": token, **doc}) as r:
            body = await r.json()
            latencies.append((path, time.perf_counter() - t))
            if r.status != 200:
                raise RuntimeError(f"{path}: {r.status} {body}")
            return body

    start = await post("/api/start", {"environment": {"audio_confirmed": True, "user_agent": "load test"}})
    sid, seq, acked = start["start"], 0, -1
    page = f"load-{token[:8]}"

    async def fetch(clip):
        """The clip, as the page's video element loads it (the server records that it was served)."""
        t = time.perf_counter()
        async with session.get(f"{url}/clip/{token}/{clip}.mp4") as r:
            await r.read()
            latencies.append(("/clip", time.perf_counter() - t))
            if r.status != 200:
                raise RuntimeError(f"clip {clip}: {r.status}")

    async def send(*events, pause=True):
        nonlocal seq, acked
        batch = []
        for e in events:
            batch.append({"seq": seq, **e})
            seq += 1
        reply = await post("/api/events", {"start": sid, "events": batch, "page": page})
        acked = reply["ack"]
        if burst and rng.random() < 0.3:  # a lost reply: the page sends the same batch again
            again = await post("/api/events", {"start": sid, "events": batch, "page": page})
            assert again["duplicates"] == len(batch)
        if pause:
            await asyncio.sleep(rng.uniform(0.05, 0.4))

    for step in start["steps"]:
        kind, clip = step["kind"], step["clip"]
        if kind == "consent":
            await send({"event": "consent", "data": {"accepted": True}})
        elif kind == "instructions":
            await send({"event": "instructions"})
        elif kind == "break":
            await send({"event": "break_start"}, {"event": "break_end"})
        elif kind == "first":  # in real time: the server refuses a viewing that ends sooner than its clip plays
            f = {"clip": clip, "phase": "first"}
            await fetch(clip)
            await send({"event": "clip_start", **f, "media_time_us": 0}, pause=False)
            t0 = time.monotonic()

            async def at(media_s, t0=t0):
                await asyncio.sleep(max(0.0, t0 + media_s - time.monotonic()))
            for a, b in plan.get(clip, {}).get("first", []):
                await at(a)
                await send({"event": "mark_press", **f, "media_time_us": int(a * 1e6)}, pause=False)
                await at(b)
                await send({"event": "mark_release", **f, "media_time_us": int(b * 1e6)}, pause=False)
            dur = start["clips"][clip]["duration_s"]
            await at(dur)
            await send({"event": "clip_end", **f, "media_time_us": int(dur * 1e6)})
        elif kind == "repeated":
            await fetch(clip)
            f = {"clip": clip, "phase": "repeated"}
            us = [[int(a * 1e6), int(b * 1e6)] for a, b in plan.get(clip, {}).get("repeated", [])]
            await send({"event": "clip_start", **f, "media_time_us": 0},
                       {"event": "intervals_final", **f, "data": {"intervals_us": us,
                                                                 "edges_live": [[False, False]] * len(us)}})
        elif kind == "end":
            await send({"event": "session_end", "data": {"reason": "completed"}})
    return acked + 1


async def crowd(url: str, pairs, plans: dict, seed: int, arrival_s: float = 0.0) -> tuple[list, list, float]:
    import aiohttp

    latencies: list[float] = []
    t = time.perf_counter()
    async with aiohttp.ClientSession(connector=aiohttp.TCPConnector(limit=0)) as s:
        counts = await asyncio.gather(*(participant(s, url, tok, plans[code], random.Random(seed + k), latencies,
                                                    burst=k % 5 == 0, arrival_s=arrival_s)
                                        for k, (tok, code) in enumerate(pairs)))
    return counts, latencies, time.perf_counter() - t


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--participants", type=int, default=200)
    p.add_argument("--out", type=Path, help="a build of tests/tiny_study.py (OUT with bundle/ and key/) to reuse")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--arrival", type=float, default=0.0, help="participants start at random moments of the first "
                   "ARRIVAL seconds (default 0: all at once)")
    p.add_argument("--keep", type=Path, help="also keep the tiny study's build here (reuse it with --out)")
    a = p.parse_args()
    import numpy as np

    from analysis.report.write import ReportSettings, build_report
    from analysis.simulation.observers import ObserverModel, write_plans
    from stimuli.bundle.key import read_key
    from study_app.online.participants import ParticipantStore
    from study_app.online.server import ServerProcess
    from study_app.protocol.input_plan import read_input_plan
    from study_app.protocol.log import read_log

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        out = a.out
        if out is None:
            sys.path.insert(0, str(ROOT / "tests"))
            from tiny_study import write_study

            from stimuli.build import build

            out = a.keep or tmp / "out"
            build(write_study(tmp), out, progress=False, previews=False)
        key = read_key(out / "key")
        logs = tmp / "logs"
        pairs = ParticipantStore.in_logs(logs).new_tokens(a.participants + 1)
        codes = [c for _, c in pairs]
        write_plans(key, tmp / "plans", codes, ObserverModel(), seed=a.seed)
        plans = {c: read_input_plan(tmp / "plans" / f"{c}.json")["marks"] for c in codes}
        server = ServerProcess(out / "bundle", logs).start()
        url = server.url
        try:
            base_counts, base_lat, base_s = asyncio.run(crowd(url, pairs[:1], plans, a.seed))
            counts, lat, wall = asyncio.run(crowd(url, pairs[1:], plans, a.seed + 1, a.arrival))
            peak_mb = _peak_rss_mb(server.proc.pid)
        finally:
            server.stop()
        recorded = {}
        for path in logs.glob("W*/*.jsonl"):
            recs = read_log(path).records  # raises on a broken chain or a malformed line
            recorded[path.parent.name] = recorded.get(path.parent.name, 0) + len(recs) - 1  # less session_start
        sent = dict(zip(codes, base_counts + counts, strict=True))
        lost = {c: (sent[c], recorded.get(c, 0)) for c in codes if sent[c] != recorded.get(c, 0)}
        stats = build_report(out / "key", logs, tmp / "report", ReportSettings(n_boot=200))
        lat_ms = np.array([x for q, x in lat if q != "/clip"]) * 1e3  # API requests (clips: below)
        base_ms = np.array([x for q, x in base_lat if q != "/clip"]) * 1e3
        by_path = {path: np.array([x for q, x in lat if q == path]) * 1e3 for path in ("/api/start", "/api/events",
                                                                                     "/clip")}
        n_events = sum(counts)
        print(f"machine: {platform.node()} ({os.cpu_count()} cores); {a.participants} participants starting within "
              f"{a.arrival:g} s, "
              f"{n_events} events in {len(lat)} requests over {wall:.1f} s ({n_events / wall:.0f} events/s)")
        p99, base99 = np.percentile(lat_ms, 99), np.percentile(base_ms, 99)
        print(f"request latency: p50 {np.percentile(lat_ms, 50):.1f} ms, p99 {p99:.1f} ms, max {lat_ms.max():.1f} ms; "
              f"one participant alone: p50 {np.percentile(base_ms, 50):.1f} ms, p99 {base99:.1f} ms; "
              f"p99 ratio {p99 / base99:.1f}x")
        print("  by request: " + "; ".join(f"{k} ({len(v)}): p50 {np.percentile(v, 50):.1f} ms, p99 "
                                         f"{np.percentile(v, 99):.1f} ms" for k, v in by_path.items()))
        print(f"server peak memory (VmHWM): {peak_mb:.0f} MB")
        print(f"events lost: {len(lost)} participants {lost if lost else ''}; logs read: {len(recorded)}; report: "
              f"{stats['data']['participants']} participants, {stats['data']['rows_scored']} scored rows, "
              f"{len(stats['data']['incomplete'])} incomplete")


def _peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


if __name__ == "__main__":
    main()
