// A judged test's trial of one clip (study_app/desktop/steps.py TrialStep): the clip plays, may be played
// again (R) up to the test's max_plays, and is answered once it has played to its end, by the keys
// or buttons (or on the slider) that the server sends with the test (study_app/protocol/screens.py
// page_record: answers, slider, anchors, confidence, record, answer_field). The screen of every
// type whose step is "trial" (conventions.paradigms STEP); each such type's module
// (paradigms/<type>.js) passes this one on.

const keyCode = (name) => (/^[0-9]$/.test(name) ? [`Digit${name}`, `Numpad${name}`] : [`Key${name}`]);

export default function trialScreen(step, mine, page) {
  const { $, video, record, listen, banner, screenShown, token } = page;
  const plan = page.plan;
  const spec = plan.tests[step.test];
  const slider = spec.slider;
  const durationUs = Math.round(plan.clips[step.clip].duration_s * 1e6);
  const fields = { clip: step.clip, phase: "trial" };
  screenShown("trial", step.clip);
  document.body.dataset.trialType = spec.type;
  document.body.dataset.test = String(step.test);
  $("text-screen").hidden = true;
  $("clip-screen").hidden = false;
  $("timeline").hidden = $("controls").hidden = true;
  $("progress").textContent = `Clip ${step.position} of ${step.total}`;
  $("answers").hidden = $("mushra").hidden = true;
  video.src = `/clip/${token}/${step.clip}.mp4`;
  let plays = 0;
  let answerable = false;
  let endedAt = 0;
  let first = null; // real_or_generated with a confidence: the answer waiting for it
  let touched = false;
  return new Promise((resolve) => {
    const offer = (options, question) => {
      $("question").textContent = question;
      const box = $("answer-buttons");
      box.replaceChildren();
      for (const [label, , value] of options) {
        const b = document.createElement("button");
        b.textContent = label;
        b.addEventListener("click", (e) => { e.currentTarget.blur(); answer(value); });
        box.appendChild(b);
      }
      const onSlider = slider && first === null;
      $("slider").hidden = $("submit").hidden = $("anchors").hidden = !onSlider;
      $("anchors").replaceChildren(...(spec.anchors || []).map((t) => Object.assign(document.createElement("span"),
                                                                                    { textContent: t })));
      $("answers").hidden = false;
      document.body.dataset.answerable = "true";
      const again = plays < step.max_plays ? `  R: play again (${step.max_plays - plays} left)` : "";
      $("hint").textContent = (onSlider ? "Move the slider (Left/Right or the mouse), then S or Submit."
        : "Answer with the keys or the buttons.") + again;
    };
    const play = async () => {
      plays += 1;
      answerable = false;
      delete document.body.dataset.answerable;
      $("answers").hidden = true;
      $("hint").textContent = "Watch the clip to its end, then answer.";
      await record("clip_start", { ...fields, media_time_us: 0 });
      video.currentTime = 0;
      video.play().catch((err) => banner(`The video could not start: ${err.message}`));
    };
    video.onended = async () => {
      if (mine !== page.generation) return resolve("stop");
      await record("clip_end", { ...fields, media_time_us: durationUs });
      answerable = true;
      endedAt = performance.now();
      offer(spec.answers, spec.params.question);
    };
    const answer = async (value) => {
      if (!answerable || mine !== page.generation) return;
      const rt = Math.round((performance.now() - endedAt) * 10) / 10;
      let data;
      if (spec.asks_confidence && first === null) {
        first = [value, rt];
        offer(spec.confidence, "How sure are you?");
        return;
      }
      if (first !== null) data = { [spec.answer_field]: first[0], confidence: value, rt_ms: first[1] };
      else data = { [spec.answer_field]: value, ...(spec.confidence_field ? { confidence: null } : {}), rt_ms: rt };
      answerable = false;
      offs.forEach((off) => off());
      delete document.body.dataset.answerable;
      $("answers").hidden = true;
      await record(spec.record, { ...fields, data });
      resolve();
    };
    const onKey = (e) => {
      if (e.code === "KeyR" && answerable && plays < step.max_plays && first === null) {
        e.preventDefault();
        return play();
      }
      if (!answerable) return;
      if (slider && first === null) {
        const s = $("slider");
        if (e.code === "ArrowLeft" || e.code === "ArrowRight") {
          e.preventDefault();
          s.value = String(Number(s.value) + (e.code === "ArrowLeft" ? -1 : 1));
          touch();
        } else if (e.code === "KeyS" && touched) {
          e.preventDefault();
          answer(Number(s.value));
        }
        return;
      }
      for (const [, name, value] of (first === null ? spec.answers : spec.confidence)) {
        if (keyCode(name).includes(e.code)) {
          e.preventDefault();
          return answer(value);
        }
      }
    };
    const touch = () => { touched = true; $("submit").disabled = false; };
    $("slider").value = "50";
    $("submit").disabled = true;
    const onSubmit = (e) => { e.currentTarget.blur(); if (touched) answer(Number($("slider").value)); };
    const offs = [listen(document, "keydown", onKey), listen($("slider"), "input", () => { $("slider").blur(); touch(); }),
                  listen($("submit"), "click", onSubmit)];
    play();
  });
}
