"""Online sessions through the server's HTTP API (aiohttp's test server on 127.0.0.1): a whole
session, the event rules (sequence numbers, duplicates, gaps, validation, consent first),
restarts and resumes, groups, and the security rules (tokens, blinding, sizes, rates, paths)."""

from __future__ import annotations

import asyncio
import json
from contextlib import asynccontextmanager

import pytest
from conftest import need_module

need_module("aiohttp")

from tiny_bundle import make_bundle  # noqa: E402

from study_app.online.participants import ParticipantStore  # noqa: E402
from study_app.online.sessions import OnlineStudy  # noqa: E402
from study_app.protocol.log import read_log  # noqa: E402


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    return make_bundle(tmp_path_factory.mktemp("online") / "bundle", seconds=(1.5, 1.5, 1.5), practice=1.0)


def run(coro):
    return asyncio.run(coro)


@asynccontextmanager
async def _served(study, **kw):
    """A test client of the study's server (127.0.0.1), closed (the server gone) on leaving."""
    from aiohttp.test_utils import TestClient, TestServer

    from study_app.online.server import make_app

    client = TestClient(TestServer(make_app(study, **kw), host="127.0.0.1"))
    await client.start_server()
    try:
        yield client
    finally:
        await client.close()


ENV = {"audio_confirmed": True, "user_agent": "test", "frame_callback": True}


class Page:
    """What the participant page does, as HTTP requests."""

    def __init__(self, client, token):
        self.c, self.token, self.seq, self.start = client, token, 0, None

    async def begin(self):
        r = await self.c.post("/api/start", json={"token": self.token, "environment": ENV})
        doc = await r.json()
        assert r.status == 200, doc
        self.start, self.seq, self.plan = doc.get("start"), 0, doc
        return doc

    async def send(self, *events, expect=200):
        batch = []
        for e in events:
            batch.append({"seq": self.seq, **e})
            self.seq += 1
        r = await self.c.post("/api/events", json={"token": self.token, "start": self.start, "events": batch})
        doc = await r.json()
        assert r.status == expect, doc
        return doc

    async def view(self, step, marks=((0.2, 0.5),), intervals=((0.1, 0.4),)):
        """A viewing as the page sends it: the clip fetched, clip_start acknowledged, then (a
        first viewing) the clip played in real time before its marks and end are posted."""
        clip, seconds = step["clip"], self.plan["clips"][step["clip"]]["duration_s"]
        f = {"clip": clip, "phase": step["kind"]}
        r = await self.c.get(f"/clip/{self.token}/{clip}.mp4")
        assert r.status == 200, await r.text()
        await r.read()
        await self.send({"event": "clip_start", **f, "media_time_us": 0})
        if step["kind"] == "first":
            await asyncio.sleep(seconds)
            evs = []
            for a, b in marks:
                evs += [{"event": "mark_press", **f, "media_time_us": int(a * 1e6), "data": {"timing": "frame"}},
                        {"event": "mark_release", **f, "media_time_us": int(b * 1e6), "data": {"timing": "frame"}}]
            evs.append({"event": "clip_end", **f, "media_time_us": int(seconds * 1e6)})
        else:
            us = [[int(a * 1e6), int(b * 1e6)] for a, b in intervals]
            evs = [{"event": "intervals_final", **f, "data": {"intervals_us": us,
                                                              "edges_live": [[False, False]] * len(us)}}]
        return await self.send(*evs)

    async def run_steps(self, steps):
        last = None
        for step in steps:
            kind = step["kind"]
            if kind == "consent":
                last = await self.send({"event": "consent", "data": {"accepted": True}})
            elif kind == "instructions":
                last = await self.send({"event": "instructions"})
            elif kind == "break":
                last = await self.send({"event": "break_start"}, {"event": "break_end"})
            elif kind in ("first", "repeated"):
                last = await self.view(step)
            elif kind == "end":
                last = await self.send({"event": "session_end", "data": {"reason": "completed"}})
        return last


def test_a_whole_session_writes_a_log_the_analysis_reads(manifest, tmp_path):
    logs = tmp_path / "logs"
    (token, code), = ParticipantStore.in_logs(logs).new_tokens(1)

    async def go():
        study = OnlineStudy(manifest, logs, completion_code="C0DE42")
        async with _served(study, return_url="https://platform.example/done?cc={code}") as c:
            p = Page(c, token)
            plan = await p.begin()
            kinds = [s["kind"] for s in plan["steps"]]
            assert kinds[:3] == ["consent", "instructions", "first"] and kinds[-1] == "end"
            assert "break" in kinds  # break_every = 2
            end = await p.run_steps(plan["steps"])
            assert end["completion"] == "C0DE42" and end["return_url"] == "https://platform.example/done?cc=C0DE42"
            again = await p.begin()  # one session per token: a completed one is not run again
            assert again == {"done": True, "completion": "C0DE42",
                             "return_url": "https://platform.example/done?cc=C0DE42"}
    run(go())
    path, = (logs / code).glob("*.jsonl")
    recs = read_log(path).records
    assert recs[0]["event"] == "session_start" and recs[0]["data"]["audio"]["device"] == "browser"
    assert recs[-1]["event"] == "session_end" and recs[-1]["data"]["reason"] == "completed"
    marks = [r for r in recs if r["event"] == "mark_press"]
    assert marks and all(r["clip_sha256"] == manifest.stimulus(r["clip"]).sha256 for r in marks)
    assert ParticipantStore.in_logs(logs).participant(code).completed
    assert token not in path.read_text() and token not in (logs / "online" / "participants.json").read_text()


def test_duplicates_are_skipped_and_a_gap_is_refused_and_counted(manifest, tmp_path):
    logs = tmp_path / "logs"
    (token, code), = ParticipantStore.in_logs(logs).new_tokens(1)

    async def go():
        study = OnlineStudy(manifest, logs)
        async with _served(study) as c:
            p = Page(c, token)
            await p.begin()
            r = await p.send({"event": "consent", "data": {"accepted": True}})
            assert r["ack"] == 0
            resent = await c.post("/api/events", json={"token": token, "start": p.start, "events": [
                {"seq": 0, "event": "consent", "data": {"accepted": True}}, {"seq": 1, "event": "instructions"}]})
            assert (await resent.json()) == {"ack": 1, "duplicates": 1}
            gap = await c.post("/api/events", json={"token": token, "start": p.start, "events": [
                {"seq": 5, "event": "break_start"}]})
            assert (await gap.json()) == {"ack": 1, "expected": 2, "gap": True, "duplicates": 0}
            return study
    study = run(go())
    events = [r["event"] for r in read_log(next((logs / code).glob("*.jsonl"))).records]
    assert events == ["session_start", "consent", "instructions"]  # once each; nothing after the gap
    assert study.store.participant(code).gaps == 1


@pytest.mark.parametrize("event, status, message", [
    ({"event": "clip_start", "clip": "s00test", "phase": "first", "media_time_us": 0}, 403,
     "no clip before an accepted consent"),
    ({"event": "session_start"}, 400, "not an event a page sends"),
    ({"event": "consent", "data": {"accepted": "yes"}}, 400, "data.accepted must be true or false"),
    ({"event": "consent", "data": {"accepted": True, "name": "Ann"}}, 400, "unexpected data"),
    ({"event": "instructions", "clip": "s00test"}, 400, "no clip, phase or media time"),
])
def test_events_are_validated(manifest, tmp_path, event, status, message):
    logs = tmp_path / "logs"
    (token, code), = ParticipantStore.in_logs(logs).new_tokens(1)

    async def go():
        async with _served(OnlineStudy(manifest, logs)) as c:
            p = Page(c, token)
            await p.begin()
            doc = await p.send(event, expect=status)
            assert message in doc["error"]
    run(go())
    assert [r["event"] for r in read_log(next((logs / code).glob("*.jsonl"))).records] == ["session_start"]


def test_clip_events_are_checked_against_the_plan_and_the_clip(manifest, tmp_path):
    logs = tmp_path / "logs"
    (token, _), = ParticipantStore.in_logs(logs).new_tokens(1)

    async def go():
        async with _served(OnlineStudy(manifest, logs)) as c:
            p = Page(c, token)
            await p.begin()
            await p.send({"event": "consent", "data": {"accepted": True}})
            doc = await p.send({"event": "clip_start", "clip": "../../key", "phase": "first", "media_time_us": 0},
                               expect=400)
            assert "is not in this session" in doc["error"]
            p.seq -= 1
            doc = await p.send({"event": "mark_press", "clip": "s00test", "phase": "first",
                                "media_time_us": 60_000_000}, expect=400)
            assert "within the clip" in doc["error"]
            p.seq -= 1
            doc = await p.send({"event": "intervals_final", "clip": "s00test", "phase": "repeated",
                                "data": {"intervals_us": [[5, 1]]}}, expect=400)
            assert "pairs of whole microseconds" in doc["error"]
    run(go())


def test_a_restarted_server_resumes_the_session_and_keeps_what_was_recorded(manifest, tmp_path):
    """The first server dies mid-clip (its open start is lost); the page starts again on the new
    one, which resumes from the logs: the clip cut short is recorded as interrupted and shown
    again only in its repeated viewing; every event acknowledged before is in the first log."""
    logs = tmp_path / "logs"
    (token, code), = ParticipantStore.in_logs(logs).new_tokens(1)

    async def go():
        async with _served(OnlineStudy(manifest, logs)) as c:  # the server is gone on leaving
            p = Page(c, token)
            plan = await p.begin()
            steps = plan["steps"]
            k = next(i for i, s in enumerate(steps) if s["kind"] == "first" and not s["practice"])
            await p.run_steps(steps[:k])
            cut = steps[k]
            await p.send({"event": "clip_start", "clip": cut["clip"], "phase": "first", "media_time_us": 0})
            await asyncio.sleep(0.35)  # the clip plays
            await p.send({"event": "mark_press", "clip": cut["clip"], "phase": "first", "media_time_us": 300_000})
        async with _served(OnlineStudy(manifest, logs)) as c2:  # a new process: nothing in memory
            old = await c2.post("/api/events", json={"token": token, "start": p.start, "events": [
                {"seq": p.seq, "event": "break_start"}]})
            assert old.status == 409 and (await old.json())["restart"] is True
            p2 = Page(c2, token)
            plan2 = await p2.begin()
            kinds = [(s["kind"], s["clip"]) for s in plan2["steps"]]
            assert kinds[0] == ("continue", None)
            assert ("first", cut["clip"]) not in kinds and ("repeated", cut["clip"]) in kinds
            end = await p2.run_steps(plan2["steps"])
            assert "completion" in end
        return cut["clip"]
    clip = run(go())
    first, second = sorted((logs / code).glob("*.jsonl"))
    a, b = read_log(first).records, read_log(second).records
    assert [r["event"] for r in a][-2:] == ["clip_start", "mark_press"]
    assert b[0]["data"]["resumes"] == [f"{code}/{first.name}"]
    assert b[1]["event"] == "clip_interrupted" and b[1]["clip"] == clip


def test_groups_stay_balanced_over_started_and_completed(tmp_path):
    store = ParticipantStore.in_logs(tmp_path / "logs")
    codes = [c for _, c in store.new_tokens(6)]
    t0 = 1_000_000.0
    assert [store.assign_group(c, 2, now=t0) for c in codes[:2]] == [1, 2]
    store.mark_completed(codes[1])  # group 1: one under way; group 2: one completed
    assert store.assign_group(codes[2], 2, now=t0 + 60) == 1  # a tie: the lower number
    assert store.assign_group(codes[3], 2, now=t0 + 120) == 2  # group 1 has two under way
    assert store.assign_group(codes[0], 2, now=t0 + 180) == 1  # kept once given
    # three hours on, group 1's two sessions count as abandoned: the next participant goes there
    assert store.assign_group(codes[4], 2, now=t0 + 3 * 3600) == 1
    assert ParticipantStore.in_logs(tmp_path / "logs").group_counts() == {1: (3, 0), 2: (2, 1)}  # read back


def test_security_rules(manifest, tmp_path):
    logs = tmp_path / "logs"
    (ta, code_a), (tb, _), (tc, _) = ParticipantStore.in_logs(logs).new_tokens(3)

    async def go():
        study = OnlineStudy(manifest, logs)
        async with _served(study, token_rate=(5.0, 5.0)) as c:
            # tokens on every request
            assert (await c.get("/s/not-a-real-token-000000")).status == 403
            r = await c.post("/api/start", json={"token": "x" * 22, "environment": ENV})
            assert r.status == 403
            assert (await c.get(f"/clip/{'y' * 22}/s00test.mp4")).status == 403
            # the audio check comes first
            r = await c.post("/api/start", json={"token": ta, "environment": {}})
            assert r.status == 400 and "audio check" in (await r.json())["error"]
            a, b = Page(c, ta), Page(c, tb)
            plan_a = await a.begin()
            await b.begin()
            # blinding: the start reply names no item, version or condition, and holds only this group's clips
            text = json.dumps(plan_a)
            for s in manifest.stimuli:
                assert s.item not in text
            assert "version" not in text and "condition" not in text and "model" not in text
            group = set(manifest.groups[study.store.participant(code_a).group])
            assert set(plan_a["clips"]) == group | {manifest.practice.id}
            # one participant cannot write into another's session
            r = await c.post("/api/events", json={"token": tb, "start": a.start, "events": [
                {"seq": 0, "event": "consent", "data": {"accepted": True}}]})
            assert r.status == 409
            # paths: a fixed list of static files, clips by id of the plan only
            for path in ("/static/../../manifest.json", "/static/%2e%2e%2fmanifest.json", "/static/index.html",
                         f"/clip/{ta}/..%2fmanifest.mp4", f"/clip/{ta}/nope.mp4"):
                assert (await c.get(path)).status in (403, 404), path
            # no clip before consent; then the clip the plan is at, with a range request (browsers seek with them)
            await asyncio.sleep(1.0)  # the token's bucket (5 a second here) refills
            clip_id = manifest.practice.id
            r = await c.get(f"/clip/{ta}/{clip_id}.mp4", headers={"Range": "bytes=0-99"})
            assert r.status == 404 and (await r.json())["rule"] == "clip"
            await a.send({"event": "consent", "data": {"accepted": True}})
            r = await c.get(f"/clip/{ta}/{clip_id}.mp4", headers={"Range": "bytes=0-99"})
            assert r.status == 206 and len(await r.read()) == 100
            # sizes and rates
            big = {"token": ta, "start": a.start, "events": [{"seq": 0, "event": "instructions"}] * 3000}
            assert (await c.post("/api/events", json=big)).status == 413
            statuses = [(await c.get(f"/s/{tc}")).status for _ in range(12)]
            assert 429 in statuses and statuses[0] == 200
            # headers
            r = await c.get(f"/s/{tb}")
            assert "default-src 'self'" in r.headers["Content-Security-Policy"]
            assert r.headers["Referrer-Policy"] == "no-referrer"
    run(go())


def test_external_ids_map_to_codes_and_never_reach_the_log(manifest, tmp_path):
    logs = tmp_path / "logs"
    pid = "5f2a9c0e1b3d4a6f7e8c9b0a"

    async def go():
        study = OnlineStudy(manifest, logs)
        async with _served(study, external_ids=True) as c:
            r = await c.get(f"/p?pid={pid}", allow_redirects=False)
            assert r.status == 302
            link = r.headers["Location"]
            r2 = await c.get(f"/p?pid={pid}", allow_redirects=False)
            assert r2.headers["Location"] == link  # the same participant comes back to the same session
            assert (await c.get("/p?pid=Jane%20Doe", allow_redirects=False)).status == 403
            token = link.rsplit("/", 1)[1]
            await Page(c, token).begin()
    run(go())
    path, = logs.glob("W*/*.jsonl")
    assert pid not in path.read_text() and pid not in (logs / "online" / "participants.json").read_text()
