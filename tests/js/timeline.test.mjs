// The participant page's logic (study_app/online/web/timeline.js), with Node's own test runner.
import assert from "node:assert/strict";
import { test } from "node:test";

import { Intervals, Outbox, frameAt, merge } from "../../study_app/online/web/timeline.js";

test("merge unites overlapping and touching intervals and turns reversed ones round", () => {
  assert.deepEqual(merge([[3, 4], [1, 2], [2, 2.5], [5, 4.5], [6, 6]]), [[1, 2.5], [3, 4], [4.5, 5]]);
  assert.deepEqual(merge([[3, 4], [4, 4.5]]), [[3, 4.5]]);
  assert.deepEqual(merge([]), []);
});

test("intervals record which edges were set while playing", () => {
  const ivs = new Intervals();
  assert.equal(ivs.add(1, 2, true, false), true);
  ivs.add(5, 4, false, true); // set backwards: the live flags follow their edges
  assert.deepEqual(ivs.list, [[1, 2], [4, 5]]);
  assert.deepEqual(ivs.edgesLive(), [[true, false], [true, false]]);
  assert.deepEqual(ivs.micros(), [[1000000, 2000000], [4000000, 5000000]]);
  assert.equal(ivs.add(3, 3, true, true), false); // empty: ignored
});

test("moving an edge places it (not live) and can merge intervals; delete removes the one at t", () => {
  const ivs = new Intervals();
  ivs.add(1, 2, true, true);
  ivs.add(3, 4, true, true);
  assert.deepEqual(ivs.edgeNear(2.05, 0.1), [0, 1]);
  ivs.moveEdge(0, 1, 2.5);
  assert.deepEqual(ivs.edgesLive(), [[true, false], [true, true]]);
  ivs.moveEdge(0, 1, 3.2); // now overlaps the second: one interval
  assert.deepEqual(ivs.list, [[1, 4]]);
  assert.equal(ivs.deleteAt(0.5), false);
  assert.equal(ivs.deleteAt(2), true);
  assert.deepEqual(ivs.list, []);
});

test("frameAt gives the media time of the last frame presented at or before the event", () => {
  const h = [{ presented: 100, media: 0 }, { presented: 133.3, media: 1 / 30 }, { presented: 166.7, media: 2 / 30 }];
  assert.equal(frameAt(h, 99), null);
  assert.equal(frameAt(h, 100), 0);
  assert.equal(frameAt(h, 150), 1 / 30);
  assert.equal(frameAt(h, 1e9), 2 / 30);
});

test("the outbox numbers events, resends after an error and drops what the server acknowledged", async () => {
  const sent = [];
  let fail = 1;
  const box = new Outbox(async (batch) => {
    sent.push(batch.map((e) => e.seq));
    if (fail-- > 0) throw new Error("network");
    return { ack: batch[batch.length - 1].seq };
  }, { retryMs: 1 });
  box.push({ event: "consent" });
  box.push({ event: "instructions" });
  await box.flush();
  assert.deepEqual(sent, [[0, 1], [0, 1]]);
  assert.equal(box.queue.length, 0);
  box.push({ event: "break_start" });
  await box.flush();
  assert.deepEqual(sent[2], [2]);
});

test("a gap reply makes the outbox resend from the number the server expects", async () => {
  const sent = [];
  let first = true;
  const box = new Outbox(async (batch) => {
    sent.push(batch.map((e) => e.seq));
    if (first) {
      first = false;
      return { ack: 0, expected: 1, gap: true };
    }
    return { ack: batch[batch.length - 1].seq };
  });
  for (let i = 0; i < 3; i++) box.push({ event: "x" });
  await box.flush();
  assert.deepEqual(sent, [[0, 1, 2], [1, 2]]);
});

test("a fatal error stops the flush and is passed on", async () => {
  const box = new Outbox(async () => {
    const e = new Error("gone");
    e.fatal = true;
    throw e;
  });
  box.push({ event: "x" });
  await assert.rejects(box.flush(), /gone/);
});
