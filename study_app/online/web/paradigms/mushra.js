// MUSHRA on the page (conventions/paradigms/mushra.py): one screen per item, as study_app/desktop/steps.py
// MushraStep: R the reference, a digit a sample, Up/Down (PageUp/PageDown: 10) the last sample's
// slider, S submits once every sample has played to its end and every slider was moved.

export default function mushraScreen(step, mine, page) {
  const { $, video, record, listen, banner, screenShown, token } = page;
  const plan = page.plan;
  const spec = plan.tests[step.test];
  const samples = step.samples;
  window.__mushraSamples = samples; // for the simulated participant (study_app/online/browser.py)
  screenShown("screen", step.clip);
  document.body.dataset.trialType = spec.type;
  document.body.dataset.test = String(step.test);
  $("text-screen").hidden = true;
  $("clip-screen").hidden = false;
  $("timeline").hidden = $("controls").hidden = true;
  $("answer-buttons").replaceChildren();
  $("slider").hidden = true;
  $("progress").textContent = `Screen ${step.position} of ${step.total}`;
  $("question").textContent = spec.params.question;
  $("anchors").hidden = false;
  $("anchors").replaceChildren(...spec.anchors.map((t) => Object.assign(document.createElement("span"),
                                                                        { textContent: t })));
  const box = $("mushra");
  box.replaceChildren();
  box.hidden = false;
  $("answers").hidden = false;
  $("submit").hidden = false;
  $("submit").disabled = false;
  const ended = new Set();
  const touched = new Set();
  let playing = null;
  let selected = 1;
  const t0 = performance.now();
  const sliders = [];
  const row = (label, k) => {
    const div = document.createElement("div");
    div.className = "mushra-row";
    const b = document.createElement("button");
    b.textContent = label;
    b.addEventListener("click", (e) => { e.currentTarget.blur(); play(k); });
    div.appendChild(b);
    if (k > 0) {
      const s = Object.assign(document.createElement("input"), { type: "range", min: 0, max: 100, step: 1, value: 50 });
      const v = Object.assign(document.createElement("span"), { textContent: "-", className: "mushra-value" });
      s.addEventListener("input", () => { s.blur(); touched.add(k); v.textContent = s.value; selected = k; });
      div.append(s, v);
      sliders.push([s, v]);
    }
    box.appendChild(div);
  };
  row("R: the reference", 0);
  samples.forEach((_, i) => row(`${i + 1}: sample ${i + 1}`, i + 1));
  const hint = (extra = "") => {
    const left = samples.filter((c) => !ended.has(c)).length;
    $("hint").textContent = `R: reference  1-${samples.length}: play a sample  Up/Down: its score  S: submit ` +
      `(${left} sample(s) still to play to the end)${extra}`;
    document.body.dataset.left = String(left);
  };
  hint();
  const play = async (k) => {
    const clip = k === 0 ? step.clip : samples[k - 1];
    if (k) selected = k;
    playing = clip;
    video.src = `/clip/${token}/${clip}.mp4`;
    await record("clip_start", { clip, phase: "trial", media_time_us: 0 });
    video.currentTime = 0;
    video.play().catch((err) => banner(`The video could not start: ${err.message}`));
  };
  return new Promise((resolve) => {
    video.onended = async () => {
      if (mine !== page.generation) return resolve("stop");
      if (playing === null) return;
      const clip = playing;
      playing = null;
      await record("clip_end", { clip, phase: "trial",
                                 media_time_us: Math.round(plan.clips[clip].duration_s * 1e6) });
      ended.add(clip);
      hint();
    };
    const submit = async () => {
      const unplayed = samples.filter((c) => !ended.has(c)).length;
      if (unplayed || touched.size < samples.length || playing !== null) {
        hint(`; still to play: ${unplayed}, to rate: ${samples.length - touched.size}`);
        return;
      }
      offs.forEach((off) => off());
      video.pause();
      box.hidden = $("answers").hidden = $("anchors").hidden = true;
      await record(spec.record, { clip: step.clip, phase: "trial",
                                       data: { scores: sliders.map(([s]) => Number(s.value)),
                                               rt_ms: Math.round((performance.now() - t0) * 10) / 10 } });
      resolve();
    };
    const onKey = (e) => {
      const digit = /^Digit([1-9])$/.exec(e.code) || /^Numpad([1-9])$/.exec(e.code);
      if (e.code === "KeyR") { e.preventDefault(); play(0); }
      else if (digit && Number(digit[1]) <= samples.length) { e.preventDefault(); play(Number(digit[1])); }
      else if (["ArrowUp", "ArrowDown", "PageUp", "PageDown"].includes(e.code)) {
        e.preventDefault();
        const [s, v] = sliders[selected - 1];
        s.value = String(Number(s.value) + { ArrowUp: 1, ArrowDown: -1, PageUp: 10, PageDown: -10 }[e.code]);
        touched.add(selected);
        v.textContent = s.value;
      } else if (e.code === "KeyS") { e.preventDefault(); submit(); }
    };
    const onSubmit = (e) => { e.currentTarget.blur(); submit(); };
    const offs = [listen(document, "keydown", onKey), listen($("submit"), "click", onSubmit)];
  });
}
