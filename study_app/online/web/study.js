// The participant page: the same session as the desktop app (study_app/desktop/steps.py), from the plan
// the server sends. Each step is a small function that shows its screen, records its events
// through the outbox and resolves when it ends. Marks in the first viewing are timed by the
// frame on screen when the key (or pointer) event arrived: requestVideoFrameCallback reports
// each frame's presentation time and media time, and a mark takes the media time of the last
// frame presented at or before the event's timeStamp. Where a browser lacks the callback, the
// fallback is video.currentTime read in the event handler (recorded as timing "currentTime").

import { Intervals, Outbox, frameAt } from "/static/timeline.js";

const token = location.pathname.split("/").filter(Boolean).pop();
// this page load's own id: the server lets the first page that posts on a start own it, and
// tells any other (a second tab on the same link) that the session is open elsewhere
const pageId = Array.from(crypto.getRandomValues(new Uint8Array(16)), (b) => b.toString(16).padStart(2, "0")).join("");
const $ = (id) => document.getElementById(id);
const video = $("video");
const hasFrameCallback = "requestVideoFrameCallback" in HTMLVideoElement.prototype;
let plan = null; // the server's reply to /api/start
let outbox = null;
let generation = 0; // bumped when the session restarts: older steps stop
let teardown = []; // what the step on screen must undo if the session restarts

class Restart extends Error {}

async function api(path, doc) {
  let r;
  try {
    r = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json" },
                            body: JSON.stringify({ token, ...doc }) });
  } catch (err) {
    banner("The connection to the study server was lost; retrying ...");
    throw err;
  }
  const body = await r.json().catch(() => ({}));
  banner(null);
  if (!r.ok) {
    const e = new Error(body.error || `HTTP ${r.status}`);
    e.status = r.status;
    e.body = body;
    e.fatal = r.status !== 429 && r.status < 500;
    throw e;
  }
  return body;
}

function banner(text) {
  $("banner").hidden = !text;
  $("banner").textContent = text || "";
}

let screens = 0; // each screen shown gets the next number (document.body.dataset: screen, screenNo)

function screenShown(kind, clip = null) {
  if (clip) document.body.dataset.clip = clip;
  else delete document.body.dataset.clip;
  document.body.dataset.screen = kind;
  document.body.dataset.screenNo = String(++screens);
}

function showText(text, buttons, kind = "text") {
  screenShown(kind);
  $("clip-screen").hidden = true;
  $("text-screen").hidden = false;
  $("text").textContent = text;
  const box = $("buttons");
  box.replaceChildren();
  return new Promise((resolve) => {
    const keys = {};
    for (const [label, key, value] of buttons) {
      const b = document.createElement("button");
      b.textContent = label;
      b.addEventListener("click", () => done(value));
      box.appendChild(b);
      keys[key] = value;
    }
    const onKey = (e) => {
      const code = e.code === "NumpadEnter" ? "Enter" : e.code;
      if (code in keys) {
        e.preventDefault();
        done(keys[code]);
      }
    };
    function done(value) {
      off();
      resolve(value);
    }
    // no button takes the focus: Enter or Space on a focused button would click it (at the
    // consent screen only Y, N or a click may answer)
    const off = listen(document, "keydown", onKey);
  });
}

function record(event, fields = {}) {
  outbox.push({ event, client_ms: performance.now(), ...fields });
  return outbox.flush().catch(onSendError);
}

function onSendError(err) {
  if (err.status === 409 && err.body && err.body.restart) restart();
  else if (err.status === 409 && err.body && err.body.rule === "another-window") {
    generation++; // this page's steps stop here
    if (outbox) outbox.stopped = true;
    video.pause();
    teardown.splice(0).forEach((f) => f());
    showText("This session was opened in another window. Please close this one.", [], "closed");
  } else banner(`The study server refused an event: ${err.message}`);
}

// --- audio check, start ---

async function audioCheck() {
  const audio = new Audio("/sound/check.wav");
  for (;;) {
    await showText("Before we start: this study needs sound. Turn your sound on and play the test tone.",
                   [["Play the tone", "Enter", "play"]], "audio");
    await audio.play().catch(() => {});
    await new Promise((r) => { audio.onended = r; setTimeout(r, 2000); });
    const heard = await showText("Did you hear the tone?", [["Yes, I heard it (Y)", "KeyY", true],
                                                            ["No, play it again (N)", "KeyN", false]], "audio-heard");
    if (heard) return;
  }
}

async function begin() {
  const mine = ++generation;
  const env = { audio_confirmed: true, user_agent: navigator.userAgent, frame_callback: hasFrameCallback,
                webdriver: navigator.webdriver === true, // an automated browser: the log says so
                screen: { width: screen.width, height: screen.height } };
  let reply;
  for (;;) {
    try {
      reply = await api("/api/start", { environment: env });
      break;
    } catch (err) {
      if (err.fatal) return showText(`This link cannot start a session: ${err.message}`, [], "refused");
      await new Promise((r) => setTimeout(r, 1000));
    }
  }
  if (mine !== generation) return;
  if (reply.done) return finished(reply);
  plan = reply;
  await loadScreens(plan.steps);
  if (mine !== generation) return;
  outbox = new Outbox((events) => api("/api/events", { start: plan.start, events, page: pageId }));
  for (const step of plan.steps) {
    if (mine !== generation) return;
    const stop = await STEPS[step.kind](step, mine);
    if (stop === "stop" || mine !== generation) return;
  }
}

function restart() {
  if (outbox) outbox.stopped = true;
  video.pause();
  teardown.splice(0).forEach((f) => f());
  begin();
}

function listen(target, type, fn) {
  target.addEventListener(type, fn);
  const off = () => target.removeEventListener(type, fn);
  teardown.push(off);
  return off;
}

// --- steps (kinds as in study_app/protocol/session.py) ---

const STEPS = {
  async consent() {
    // the study's consent text asks its own question; the buttons answer it
    const yes = await showText(plan.texts.consent.trim(),
                               [["I agree (Y)", "KeyY", true], ["I do not agree (N)", "KeyN", false]], "consent");
    await record("consent", { data: { accepted: yes } });
    if (!yes) {
      await record("session_end", { data: { reason: "consent declined" } });
      await showText("Thank you. The session has ended.", [], "ended");
      return "stop";
    }
  },
  async continue() {
    await showText("The session continues where it stopped.", [["Continue (Enter)", "Enter", true]], "continue");
  },
  async instructions() {
    await showText(`${plan.texts.instructions.trim()}`, [["Begin the practice (Enter)", "Enter", true]],
                   "instructions");
    await record("instructions");
  },
  async break() {
    await record("break_start");
    await showText("Take a short break. Go on when you are ready.", [["Go on (Enter)", "Enter", true]], "break");
    await record("break_end");
  },
  async end() {
    const last = await record("session_end", { data: { reason: "completed" } });
    finished(last || {});
    return "stop";
  },
  first: (step, mine) => viewing(step, mine, firstViewing),
  repeated: (step, mine) => viewing(step, mine, repeatedViewing),
  async test_intro(step) {
    const spec = plan.tests[step.test];
    await showText(`${spec.intro} ${step.total} ${spec.unit}.`,
                   [["Begin (Enter)", "Enter", true]], "test_intro");
    await record("test_start");
  },
  // a judged test's trial or screen: its type's module (paradigms/<type>.js, loaded by name)
  trial: (step, mine) => typeScreens[step.type](step, mine, page),
  screen: (step, mine) => typeScreens[step.type](step, mine, page),
};

// What a type's screen module gets of the page (the plan and the generation as they are now).
const page = {
  $, video, record, listen, banner, screenShown, token,
  get plan() { return plan; },
  get generation() { return generation; },
};
const typeScreens = {}; // a judged type's name -> its screen (step, mine, page) => Promise

async function loadScreens(steps) {
  // each judged type of the session's steps: /static/paradigms/<type>.js (the server serves the
  // registered types' modules only: study_app/online/server.py)
  for (const name of new Set(steps.map((s) => s.type).filter(Boolean))) {
    if (!(name in typeScreens)) typeScreens[name] = (await import(`/static/paradigms/${name}.js`)).default;
  }
}

// The end screen: the completion code (and the way back to the platform), or why the server
// withheld the code.
function finished({ completion, return_url: returnUrl, withheld }) {
  const text = completion ? `The session is complete. Thank you!\n\nYour completion code: ${completion}`
    : `The session is complete. Thank you!\n\nNo completion code can be given: ${withheld || "the server gave none"}.`;
  showText(text, completion && returnUrl ? [["Return to the study platform", "Enter", true]] : [], "end").then(() => {
    if (completion && returnUrl) location.href = returnUrl;
  });
}

function clipFields(step) {
  // the participant's own clip id and phase: what every clip event carries
  return { clip: step.clip, phase: step.kind };
}

async function viewing(step, mine, run) {
  screenShown(step.kind, step.clip);
  $("text-screen").hidden = true;
  $("clip-screen").hidden = false;
  $("progress").textContent = step.practice ? "Practice" : `Clip ${step.position} of ${plan.n_clips}`;
  $("timeline").hidden = $("controls").hidden = step.kind !== "repeated";
  video.src = `/clip/${token}/${step.clip}.mp4`;
  await record("clip_start", { ...clipFields(step), media_time_us: 0 });
  return run(step, mine);
}

function watchFrames() {
  const history = [];
  let on = true;
  if (hasFrameCallback) {
    const cb = (now, meta) => {
      if (!on) return;
      history.push({ presented: meta.presentationTime ?? now, media: meta.mediaTime });
      if (history.length > 4000) history.splice(0, 2000);
      video.requestVideoFrameCallback(cb);
    };
    video.requestVideoFrameCallback(cb);
  }
  return { history, stop: () => { on = false; } };
}

function markKey(e) {
  const k = plan.settings.mark_key;
  if (k === "Space") return e.code === "Space";
  if (k === "Return") return e.code === "Enter" || e.code === "NumpadEnter";
  if (["Shift", "Control", "Alt"].includes(k)) return e.key === k;
  return e.code === (/^[0-9]$/.test(k) ? `Digit${k}` : `Key${k.toUpperCase()}`);
}

function firstViewing(step, mine) {
  $("hint").textContent = `Hold ${plan.settings.mark_key === "Space" ? "the space bar" : plan.settings.mark_key} ` +
    "(or press and hold on the video) while the face looks unnatural.";
  const frames = watchFrames();
  const durationUs = Math.round(plan.clips[step.clip].duration_s * 1e6);
  let held = false;
  const early = [];
  const markAt = (event, ev, data = {}) => {
    held = event === "mark_press";
    let media;
    if (hasFrameCallback) {
      media = frameAt(frames.history, ev.timeStamp);
      if (media === null) {
        early.push([event, data]); // before the first frame: logged with that frame's time
        return;
      }
      data = { ...data, timing: "frame" };
    } else {
      media = video.currentTime;
      data = { ...data, timing: "currentTime" };
    }
    record(event, { ...clipFields(step), media_time_us: Math.min(durationUs, Math.round(media * 1e6)), data });
  };
  const flushEarly = () => {
    const media = frameAt(frames.history, performance.now());
    if (media === null) return;
    for (const [event, data] of early.splice(0))
      record(event, { ...clipFields(step), media_time_us: Math.round(media * 1e6),
                      data: { ...data, before_first_frame: true, timing: "frame" } });
  };
  const down = (e) => {
    if (!markKey(e)) return;
    e.preventDefault();
    if (!e.repeat && !held) markAt("mark_press", e);
  };
  const up = (e) => {
    if (!markKey(e)) return;
    e.preventDefault();
    if (held) markAt("mark_release", e);
  };
  const pdown = (e) => { if (!held) markAt("mark_press", e, { input: "pointer" }); };
  const pup = (e) => { if (held) markAt("mark_release", e, { input: "pointer" }); };
  const stage = $("stage");
  const offs = [listen(document, "keydown", down), listen(document, "keyup", up),
                listen(stage, "pointerdown", pdown), listen(stage, "pointerup", pup),
                listen(stage, "pointercancel", pup)];
  const timer = setInterval(() => early.length && flushEarly(), 20);
  teardown.push(() => { clearInterval(timer); frames.stop(); });
  return new Promise((resolve) => {
    video.onended = async () => {
      clearInterval(timer);
      frames.stop();
      offs.forEach((off) => off());
      if (mine !== generation) return resolve("stop");
      if (early.length) early.splice(0).forEach(([event, data]) =>
        record(event, { ...clipFields(step), media_time_us: 0, data: { ...data, before_first_frame: true } }));
      if (held) {
        held = false;
        record("mark_release", { ...clipFields(step), media_time_us: durationUs,
                                 data: { closed_at_clip_end: true } });
      }
      await record("clip_end", { ...clipFields(step), media_time_us: durationUs });
      resolve();
    };
    video.currentTime = 0;
    video.play().catch((err) => banner(`The video could not start: ${err.message}`));
  });
}

function repeatedViewing(step, mine) {
  $("hint").textContent = "Space: play/pause  Left/Right: 1 s  Home/End  [ ]: start/end of an unnatural stretch  " +
    "Delete: remove the stretch at the playhead  Enter: confirm. Drag on the bar to mark or move an edge.";
  const duration = plan.clips[step.clip].duration_s;
  const ivs = new Intervals();
  let pending = null;
  const track = $("track");
  const draw = () => {
    track.querySelectorAll(".interval").forEach((n) => n.remove());
    for (const [a, b] of ivs.list) {
      const d = document.createElement("div");
      d.className = "interval";
      d.style.left = `${(100 * a) / duration}%`;
      d.style.width = `${(100 * (b - a)) / duration}%`;
      track.appendChild(d);
    }
    $("playhead").style.left = `${(100 * video.currentTime) / duration}%`;
  };
  const seek = (t) => { video.currentTime = Math.max(0, Math.min(duration, t)); };
  return new Promise((resolve) => {
    const act = (code) => {
      const t = video.currentTime;
      const playing = !video.paused && !video.ended;
      if (code === "Space") (playing ? video.pause() : video.play());
      else if (code === "ArrowLeft") seek(t - 1);
      else if (code === "ArrowRight") seek(t + 1);
      else if (code === "Home") seek(0);
      else if (code === "End") seek(duration);
      else if (code === "BracketLeft") pending = [t, playing];
      else if (code === "BracketRight" && pending) {
        ivs.add(pending[0], t, pending[1], playing);
        pending = null;
      } else if (code === "Delete" || code === "Backspace") ivs.deleteAt(t);
      else if (code === "Enter" || code === "NumpadEnter") return confirm();
      else return false;
      draw();
      return true;
    };
    const onKey = (e) => { if (act(e.code)) e.preventDefault(); };
    const buttons = [...$("controls").querySelectorAll("button")];
    const onButton = (e) => {
      e.currentTarget.blur(); // else Space or Enter would press it again besides their own action
      act(e.currentTarget.dataset.key);
    };
    let drag = null;
    const timeOf = (e) => {
      const r = track.getBoundingClientRect();
      return Math.max(0, Math.min(duration, ((e.clientX - r.left) / r.width) * duration));
    };
    const pdown = (e) => {
      const t = timeOf(e);
      const near = ivs.edgeNear(t, (8 / track.getBoundingClientRect().width) * duration);
      drag = near ? { edge: near } : { from: t };
      track.setPointerCapture(e.pointerId);
    };
    const pup = (e) => {
      if (!drag) return;
      const t = timeOf(e);
      if (drag.edge) ivs.moveEdge(drag.edge[0], drag.edge[1], t);
      else ivs.add(drag.from, t, false, false);
      drag = null;
      draw();
    };
    const tick = setInterval(draw, 100);
    teardown.push(() => clearInterval(tick));
    let offs = [];
    const confirm = async () => {
      clearInterval(tick);
      offs.forEach((off) => off());
      video.pause();
      if (mine !== generation) return resolve("stop");
      await record("intervals_final", { ...clipFields(step), data: { intervals_us: ivs.micros(),
                                                                      edges_live: ivs.edgesLive() } });
      resolve();
      return true;
    };
    offs = [listen(document, "keydown", onKey), ...buttons.map((b) => listen(b, "click", onButton)),
            listen(track, "pointerdown", pdown), listen(track, "pointerup", pup)];
    video.onended = null;
    video.currentTime = 0;
    draw();
    video.play().catch((err) => banner(`The video could not start: ${err.message}`));
  });
}

window.addEventListener("DOMContentLoaded", async () => {
  await audioCheck();
  begin();
});
