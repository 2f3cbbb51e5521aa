"""A hostile participant against the real server (``python -m study_app serve`` in its own process
on 127.0.0.1), over plain HTTP as any script could send it: every attack of issue 24 is refused
with a 4xx that names the rule it broke, a refused request writes nothing to any log, no request
gets a 5xx, and no completion code comes without a complete plan whose first viewings could have
been watched. The suite runs its attacks, kills the server with SIGKILL in the middle of a
session, starts it again on the same logs, and runs them again: the outcome is the same."""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor

import pytest
from conftest import need_module

need_module("aiohttp")

from tiny_bundle import make_bundle  # noqa: E402

from study_app.online.participants import ParticipantStore  # noqa: E402
from study_app.protocol.log import read_log  # noqa: E402

ENV = {"audio_confirmed": True, "user_agent": "hostile test"}
STATUSES: list[int] = []  # every status the server answered in this module


def http(method: str, url: str, body: bytes | dict | None = None, headers: dict | None = None):
    """(status, JSON reply or raw bytes) of one request; never raises for an HTTP status."""
    data = json.dumps(body).encode() if isinstance(body, dict) else body
    req = urllib.request.Request(url, data=data, method=method,
                                 headers={"Content-Type": "application/json", **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            status, raw = r.status, r.read()
    except urllib.error.HTTPError as e:
        status, raw = e.code, e.read()
    STATUSES.append(status)
    try:
        return status, json.loads(raw)
    except ValueError:
        return status, raw


class NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *a, **k):
        return None


def get_no_redirect(url: str, headers: dict | None = None):
    opener = urllib.request.build_opener(NoRedirect)
    try:
        with opener.open(urllib.request.Request(url, headers=headers or {}), timeout=30) as r:
            STATUSES.append(r.status)
            return r.status, r.headers
    except urllib.error.HTTPError as e:
        STATUSES.append(e.code)
        return e.code, e.headers


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from study_app.online.server import ServerProcess

    root = tmp_path_factory.mktemp("hostile")
    manifest = make_bundle(root / "bundle", seconds=(1.5, 1.5, 1.5), practice=1.0)
    server = ServerProcess(root / "bundle", root / "logs", options=["--external-ids", "--id-format", "prolific"])
    server.start()
    yield {"root": root, "manifest": manifest, "server": server, "logs": root / "logs"}
    server.stop()
    assert STATUSES and max(STATUSES) < 500, f"a 5xx was answered: {sorted(set(STATUSES))}"


def snapshot(logs) -> dict:
    return {p: p.read_bytes() for p in logs.rglob("*.jsonl")}


class Page:
    """A participant's page as raw HTTP: it can do everything the real page does, and more."""

    def __init__(self, world, token=None):
        self.w, self.url = world, world["server"].url
        if token is None:
            ((token, self.code),) = ParticipantStore.in_logs(world["logs"]).new_tokens(1)
        self.token, self.seq, self.page = token, 0, f"page-{id(self)}"

    def begin(self):
        status, doc = http("POST", self.url + "/api/start", {"token": self.token, "environment": ENV})
        assert status == 200, doc
        self.plan, self.start_id, self.seq = doc, doc.get("start"), 0
        return doc

    def post(self, *events, seq=None, page=None):
        batch = []
        for e in events:
            batch.append({"seq": self.seq if seq is None else seq, **e})
            if seq is None:
                self.seq += 1
        return http("POST", self.url + "/api/events", {"token": self.token, "start": self.start_id, "events": batch,
                                                       "page": page or self.page})

    def ok(self, *events):
        status, doc = self.post(*events)
        assert status == 200, doc
        return doc

    def refused(self, *events, status, rule, **kw):
        """Post and expect a refusal: its status and rule, and not a byte written to any log."""
        before = snapshot(self.w["logs"])
        seq = self.seq
        got, doc = self.post(*events, **kw)
        assert (got, doc.get("rule")) == (status, rule), doc
        assert "completion" not in doc
        assert snapshot(self.w["logs"]) == before, "a refused request wrote to a log"
        self.seq = seq  # nothing was recorded: the numbers are free again
        return doc

    def fetch(self, clip):
        req = urllib.request.Request(f"{self.url}/clip/{self.token}/{clip}.mp4")
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                r.read()
                STATUSES.append(r.status)
                return r.status
        except urllib.error.HTTPError as e:
            STATUSES.append(e.code)
            return e.code

    def clip_steps(self):
        return [s for s in self.plan["steps"] if s["kind"] in ("first", "repeated")]

    def dur(self, clip):
        return self.plan["clips"][clip]["duration_s"]

    def consent(self):
        self.ok({"event": "consent", "data": {"accepted": True}}, {"event": "instructions"})

    def watch(self, step, marks=((0.2, 0.4),)):
        """A viewing as the real page does it (fetched, real time)."""
        clip, f = step["clip"], {"clip": step["clip"], "phase": step["kind"]}
        assert self.fetch(clip) == 200
        self.ok({"event": "clip_start", **f, "media_time_us": 0})
        if step["kind"] == "first":
            time.sleep(self.dur(clip))
            evs = []
            for a, b in marks:
                evs += [{"event": "mark_press", **f, "media_time_us": int(a * 1e6)},
                        {"event": "mark_release", **f, "media_time_us": int(b * 1e6)}]
            return self.ok(*evs, {"event": "clip_end", **f, "media_time_us": int(self.dur(clip) * 1e6)})
        return self.ok({"event": "intervals_final", **f, "data": {"intervals_us": [[100_000, 400_000]]}})

    def rest(self, steps):
        last = None
        for s in steps:
            if s["kind"] in ("first", "repeated"):
                last = self.watch(s)
            elif s["kind"] == "break":
                last = self.ok({"event": "break_start"}, {"event": "break_end"})
            elif s["kind"] == "end":
                last = self.ok({"event": "session_end", "data": {"reason": "completed"}})
            elif s["kind"] == "consent":
                last = self.ok({"event": "consent", "data": {"accepted": True}})
            elif s["kind"] == "instructions":
                last = self.ok({"event": "instructions"})
        return last

    def logs(self):
        return sorted((self.w["logs"] / self.code).glob("*.jsonl"))


# --- the attacks: each takes the world and asserts the outcome ---

def attack_completion_without_watching(w):
    """clip_end and an empty intervals_final for every clip, no clip_start, nothing downloaded."""
    p = Page(w)
    p.begin()
    p.consent()
    for s in p.clip_steps():
        f = {"clip": s["clip"], "phase": s["kind"]}
        if s["kind"] == "first":
            p.refused({"event": "clip_end", **f, "media_time_us": int(p.dur(s["clip"]) * 1e6)}, status=409,
                      rule="plan")
        else:
            p.refused({"event": "intervals_final", **f, "data": {"intervals_us": []}}, status=409, rule="plan")
    p.refused({"event": "session_end", "data": {"reason": "completed"}}, status=409, rule="plan")
    assert not ParticipantStore.in_logs(w["logs"]).participant(p.code).completed


def attack_a_first_viewing_ended_too_soon(w):
    """The clip fetched and started, and its end posted at once: refused, the start closed; the
    next start records the clip as interrupted, with the reason, and no second first viewing."""
    p = Page(w)
    p.begin()
    p.consent()
    steps = p.clip_steps()
    p.watch(steps[0])
    p.watch(steps[1])  # the practice, watched in real time
    clip = steps[2]["clip"]
    f = {"clip": clip, "phase": "first"}
    assert p.fetch(clip) == 200
    p.ok({"event": "clip_start", **f, "media_time_us": 0})
    doc = p.refused({"event": "mark_press", **f, "media_time_us": 500_000},
                    {"event": "clip_end", **f, "media_time_us": 1_500_000}, status=409, rule="watch")
    assert doc["restart"] is True and "cannot have played that far" in doc["error"]
    p.refused({"event": "clip_end", **f, "media_time_us": 1_500_000}, status=409, rule="start")  # closed
    plan = p.begin()
    assert ("first", clip) not in [(s["kind"], s["clip"]) for s in plan["steps"]]
    rec = next(r for r in read_log(p.logs()[-1]).records if r["event"] == "clip_interrupted")
    assert rec["clip"] == clip and "cannot have played that far" in rec["data"]["why"]


def attack_a_first_viewing_whose_clip_was_never_fetched(w):
    p = Page(w)
    p.begin()
    p.consent()
    clip = p.clip_steps()[0]["clip"]  # the practice
    f = {"clip": clip, "phase": "first"}
    p.ok({"event": "clip_start", **f, "media_time_us": 0})
    time.sleep(p.dur(clip))  # as long as the clip plays, but it was never downloaded
    doc = p.refused({"event": "clip_end", **f, "media_time_us": int(p.dur(clip) * 1e6)}, status=409, rule="watch")
    assert "never downloaded" in doc["error"]


def attack_clips_out_of_turn(w):
    """No clip before consent; then only the clip the plan is at (not the next one, not another
    group's, not a path)."""
    p = Page(w)
    p.begin()
    clips = [s["clip"] for s in p.clip_steps()]
    assert p.fetch(clips[0]) == 404
    p.consent()
    assert p.fetch(clips[0]) == 200
    assert p.fetch(clips[2]) == 404  # a later clip: not before its viewing
    other = {s.id for s in w["manifest"].stimuli} - set(clips)
    assert all(p.fetch(c) == 404 for c in other)


def attack_off_the_plan(w):
    p = Page(w)
    p.begin()
    p.consent()
    steps = p.clip_steps()
    practice, c1, c3 = steps[0]["clip"], steps[2]["clip"], steps[6]["clip"]
    p.refused({"event": "clip_start", "clip": c3, "phase": "repeated", "media_time_us": 0}, status=409, rule="plan")
    p.refused({"event": "clip_start", "clip": c1, "phase": "first", "media_time_us": 0}, status=409, rule="plan")
    p.refused({"event": "clip_end", "clip": practice, "phase": "first", "media_time_us": 1_000_000}, status=409,
              rule="plan")  # a clip never started
    p.ok({"event": "clip_start", "clip": practice, "phase": "first", "media_time_us": 0})
    time.sleep(0.3)
    p.refused({"event": "mark_release", "clip": practice, "phase": "first", "media_time_us": 100_000}, status=409,
              rule="plan")  # a release with no press
    assert p.fetch(practice) == 200
    time.sleep(p.dur(practice))
    p.ok({"event": "clip_end", "clip": practice, "phase": "first", "media_time_us": 1_000_000})
    p.refused({"event": "clip_start", "clip": practice, "phase": "first", "media_time_us": 0}, status=409,
              rule="plan")  # a second first viewing of a finished clip


def attack_writing_after_the_end(w):
    p = Page(w)
    p.begin()
    p.ok({"event": "consent", "data": {"accepted": False}}, {"event": "session_end",
                                                              "data": {"reason": "consent declined"}})
    p.refused({"event": "instructions"}, status=409, rule="ended")
    p.refused({"event": "session_end", "data": {"reason": "completed"}}, status=409, rule="ended")


def attack_invalid_json_and_fields(w):
    p = Page(w)
    p.begin()
    url = w["server"].url + "/api/events"
    body = '{"token": "%s", "start": "%s", "events": [{"seq": 0, "event": "consent", "data": {"accepted": true}, ' \
           '"client_ms": %s}]}'
    for bad in ("NaN", "Infinity", "-Infinity"):
        before = snapshot(w["logs"])
        status, doc = http("POST", url, (body % (p.token, p.start_id, bad)).encode())
        assert (status, doc["rule"]) == (400, "json") and "NaN" in doc["error"]
        assert snapshot(w["logs"]) == before
    deep = f'{{"token": "{p.token}", "start": "{p.start_id}", "events": ' + "[" * 20_000 + "]" * 20_000 + "}"
    status, doc = http("POST", url, deep.encode())
    assert (status, doc["rule"]) == (400, "json") and "nested" in doc["error"]
    status, doc = http("POST", url, b"\xff\xfe not even text")
    assert (status, doc["rule"]) == (400, "json")
    for event, message in [
            ({"event": "consent", "data": {"accepted": True}, "admin": True}, "unknown field"),
            ({"event": "consent", "data": {"accepted": "yes"}}, "data.accepted must be true or false"),
            ({"event": "consent", "data": {"accepted": True}, "client_ms": True}, "client_ms"),
            ({"event": "consent", "data": {"accepted": True}, "client_ms": 1e300}, "client_ms"),
            ({"event": "session_start"}, "not an event a page sends"),
            ({"event": "clip_interrupted", "clip": "s00test", "phase": "first"}, "not an event a page sends")]:
        doc = p.refused(event, status=400, rule="fields")
        assert message in doc["error"]
    p.refused({"event": "consent"}, seq=True, status=400, rule="seq")
    p.refused({"event": "consent"}, seq=-1, status=400, rule="seq")
    p.ok({"event": "consent", "data": {"accepted": True}}, {"event": "instructions"})
    practice = p.clip_steps()[0]["clip"]
    for event in ({"event": "clip_start", "clip": practice, "phase": "first", "media_time_us": 0.5},
                  {"event": "clip_start", "clip": practice, "phase": "first", "media_time_us": None},
                  {"event": "clip_start", "clip": practice, "phase": "first", "media_time_us": 10**12},
                  {"event": "clip_start", "clip": practice, "phase": "third", "media_time_us": 0}):
        p.refused(event, status=400, rule="fields")
    p.ok({"event": "clip_start", "clip": practice, "phase": "first", "media_time_us": 0})
    time.sleep(0.3)
    p.refused({"event": "mark_press", "clip": practice, "phase": "first", "media_time_us": 100_000,
               "data": {"timing": "evil"}}, status=400, rule="fields")
    # a recorded number reused for another event
    p.refused({"event": "instructions"}, seq=0, status=400, rule="seq")  # 0 was the consent


def attack_two_tabs_and_200_parallel_starts(w):
    p = Page(w)
    with ThreadPoolExecutor(max_workers=40) as pool:
        replies = list(pool.map(lambda _: http("POST", p.url + "/api/start", {"token": p.token, "environment": ENV}),
                                range(200)))
    statuses = {s for s, _ in replies}
    assert statuses <= {200, 429}, statuses  # a burst past the token's rate is asked to slow down
    starts = {d["start"] for s, d in replies if s == 200}
    assert len(starts) == 1  # one start for all of them
    assert len(p.logs()) == 1
    time.sleep(2.5)  # the token's bucket refills
    # two tabs on that start: the first to post owns it, the other is told it is open elsewhere
    a, b = Page(w, p.token), Page(w, p.token)
    a.code = b.code = p.code
    assert a.begin()["start"] == b.begin()["start"] == starts.pop()
    a.ok({"event": "consent", "data": {"accepted": True}})
    doc = b.refused({"event": "consent", "data": {"accepted": True}}, status=409, rule="another-window")
    assert doc["restart"] is False
    assert len(p.logs()) == 1
    assert [r["event"] for r in read_log(p.logs()[0]).records] == ["session_start", "consent"]


ROUNDS = iter(range(1, 100))  # each run of an attack uses addresses and ids of its own


def attack_external_ids(w):
    base, r = w["server"].url, next(ROUNDS)
    status, _ = get_no_redirect(base + "/p?pid=not-a-prolific-id", {"X-Forwarded-For": f"198.51.100.{r}"})
    assert status == 403
    before = len(ParticipantStore.in_logs(w["logs"]).participants)
    ok, limited = 0, 0
    for k in range(40):  # a flood of made-up ids from one address
        status, _ = get_no_redirect(f"{base}/p?pid={r:04x}{k:020x}", {"X-Forwarded-For": f"203.0.113.{r}"})
        ok += status == 302
        limited += status == 429
    assert ok <= 4 and limited >= 36
    assert len(ParticipantStore.in_logs(w["logs"]).participants) - before == ok
    status, headers = get_no_redirect(f"{base}/p?pid={r:04x}{0:020x}", {"X-Forwarded-For": f"203.0.113.{r}"})
    assert status == 302  # an id already known comes back to its own link, whatever the limit
    status, again = get_no_redirect(f"{base}/p?pid={r:04x}{0:020x}", {"X-Forwarded-For": f"192.0.2.{r}"})
    assert again["Location"] == headers["Location"]  # and keeps its code (and group) from anywhere
    assert get_no_redirect(f"{base}/p?pid={r:04x}{99:020x}", {"X-Forwarded-For": f"192.0.2.{100 + r}"})[0] == 302


def attack_too_many_interruptions_withhold_the_code(w):
    """Every first viewing started and abandoned by a reload (3 > the 2 allowed), the rest done:
    the plan completes, the log says so, and the completion code is withheld."""
    p = Page(w)
    p.begin()
    for _ in range(3):
        steps = p.plan["steps"]
        k = next(i for i, s in enumerate(steps) if s["kind"] == "first" and not s["practice"])
        p.rest(steps[:k])  # what comes before it (consent and the practice; an interrupted clip's repeated viewing)
        first = steps[k]
        assert p.fetch(first["clip"]) == 200
        p.ok({"event": "clip_start", "clip": first["clip"], "phase": "first", "media_time_us": 0})
        p.begin()  # a reload: the first viewing is cut short
    assert [s["kind"] for s in p.plan["steps"]].count("first") == 0
    doc = p.rest(p.plan["steps"])
    assert doc["completion"] is None and "3 first viewings were cut short" in doc["withheld"]
    assert "return_url" not in doc
    assert ParticipantStore.in_logs(w["logs"]).participant(p.code).credited is False
    assert read_log(p.logs()[-1]).records[-1]["data"]["reason"] == "completed"


def a_plausible_session_gets_the_code(w):
    p = Page(w)
    doc = p.rest(p.begin()["steps"])
    assert isinstance(doc["completion"], str) and len(doc["completion"]) == 10
    ends = [r for r in read_log(p.logs()[-1]).records if r["event"] == "clip_end"]
    assert all(r["data"]["watch"]["fetched"] and r["data"]["watch"]["elapsed_s"] >= 0.95 for r in ends)


ATTACKS = [attack_completion_without_watching, attack_a_first_viewing_ended_too_soon,
           attack_a_first_viewing_whose_clip_was_never_fetched, attack_clips_out_of_turn, attack_off_the_plan,
           attack_writing_after_the_end, attack_invalid_json_and_fields, attack_two_tabs_and_200_parallel_starts,
           attack_external_ids, attack_too_many_interruptions_withhold_the_code, a_plausible_session_gets_the_code]


@pytest.mark.parametrize("attack", ATTACKS, ids=lambda f: f.__name__)
def test_attack(world, attack):
    attack(world)


def test_after_a_kill_9_mid_session_the_same_rules_hold(world):
    """SIGKILL while a participant is in a first viewing; the server starts again on the same
    logs; the participant resumes (the clip cut short is interrupted) and every attack again
    gets the same answer."""
    p = Page(world)
    p.begin()
    p.consent()
    p.watch(p.clip_steps()[0])
    p.watch(p.clip_steps()[1])
    clip = p.clip_steps()[2]["clip"]
    assert p.fetch(clip) == 200
    p.ok({"event": "clip_start", "clip": clip, "phase": "first", "media_time_us": 0})
    world["server"].kill()
    world["server"].start()
    status, doc = p.post({"event": "clip_end", "clip": clip, "phase": "first", "media_time_us": 1_500_000})
    assert (status, doc["rule"], doc["restart"]) == (409, "start", True)  # the old start died with the server
    plan = p.begin()
    assert ("first", clip) not in [(s["kind"], s["clip"]) for s in plan["steps"]]
    doc = p.rest(plan["steps"])
    assert isinstance(doc["completion"], str)
    for log in p.logs():
        read_log(log)  # every log whole, its chain intact
    for attack in ATTACKS:
        attack(world)
