// The participant page's logic that needs no page: interval editing, the frame on screen at an
// event, and the outbox of numbered events. Plain ES module; tested with `node --test`
// (tests/js/), used by study.js.

// Union of [start, end] intervals (seconds) as sorted, non-overlapping pairs; touching ones merge.
export function merge(intervals) {
  const out = [];
  for (const [a, b] of [...intervals].map(([x, y]) => (x <= y ? [x, y] : [y, x])).sort((p, q) => p[0] - q[0] || p[1] - q[1])) {
    if (b <= a) continue;
    if (out.length && a <= out[out.length - 1][1]) out[out.length - 1][1] = Math.max(out[out.length - 1][1], b);
    else out.push([a, b]);
  }
  return out;
}

// The repeated viewing's intervals and which edges were set while the clip played (as the
// desktop app records them: per edge time, whether it was placed live).
export class Intervals {
  constructor() {
    this.list = [];
    this.live = new Set();
  }

  add(a, b, liveA, liveB) {
    if (b < a) [a, b, liveA, liveB] = [b, a, liveB, liveA];
    if (!(b > a)) return false;
    (liveA ? this.live.add(a) : this.live.delete(a));
    (liveB ? this.live.add(b) : this.live.delete(b));
    this.list = merge([...this.list, [a, b]]);
    return true;
  }

  // Remove the interval that holds time t (seconds); true if one was removed.
  deleteAt(t) {
    const n = this.list.length;
    this.list = this.list.filter(([a, b]) => !(a <= t && t <= b));
    return this.list.length < n;
  }

  // Move edge `which` (0: start, 1: end) of interval k to t; an edge dragged is placed, not live.
  moveEdge(k, which, t, live = false) {
    const iv = [...this.list[k]];
    iv[which] = t;
    this.list.splice(k, 1);
    const [a, b] = iv[0] <= iv[1] ? iv : [iv[1], iv[0]];
    if (b > a) {
      (live ? this.live.add(t) : this.live.delete(t));
      this.list = merge([...this.list, [a, b]]);
    }
  }

  // The edge nearest to t within tol seconds: [k, which] or null.
  edgeNear(t, tol) {
    let best = null;
    this.list.forEach(([a, b], k) => {
      for (const [which, x] of [[0, a], [1, b]]) {
        const d = Math.abs(x - t);
        if (d <= tol && (best === null || d < best[2])) best = [k, which, d];
      }
    });
    return best && best.slice(0, 2);
  }

  // Per interval [startLive, endLive], for intervals_final's edges_live.
  edgesLive() {
    return this.list.map(([a, b]) => [this.live.has(a), this.live.has(b)]);
  }

  // [[start_us, end_us], ...] as whole microseconds.
  micros() {
    return this.list.map(([a, b]) => [Math.round(a * 1e6), Math.round(b * 1e6)]);
  }
}

// The media time (s) of the frame on screen at `timeStamp` (ms, the event's), from the frames
// requestVideoFrameCallback reported: the last one presented at or before it; null before any.
export function frameAt(history, timeStamp) {
  let found = null;
  for (const f of history) {
    if (f.presented <= timeStamp) found = f;
    else break;
  }
  return found === null ? null : found.media;
}

// Numbered events for one start, sent in order until the server acknowledges them. `send`
// posts a batch and resolves to the server's reply ({ack, expected?}) or rejects on a network
// error; events are resent from the first one not acknowledged.
export class Outbox {
  constructor(send, { batch = 50, retryMs = 500 } = {}) {
    this.send = send;
    this.batch = batch;
    this.retryMs = retryMs;
    this.queue = [];
    this.nextSeq = 0;
    this.acked = -1;
    this.busy = null;
    this.stopped = false;
  }

  push(event) {
    const e = { seq: this.nextSeq++, ...event };
    this.queue.push(e);
    return e;
  }

  // Sends until the queue is empty (or the outbox is stopped); resolves to the last reply.
  async flush() {
    if (this.busy) return this.busy;
    this.busy = (async () => {
      let last = null;
      while (this.queue.length && !this.stopped) {
        let reply;
        try {
          reply = await this.send(this.queue.slice(0, this.batch));
        } catch (err) {
          if (err && err.fatal) throw err;
          await new Promise((r) => setTimeout(r, this.retryMs));
          continue;
        }
        last = reply;
        this.acked = Math.max(this.acked, reply.ack);
        this.queue = this.queue.filter((e) => e.seq > this.acked);
      }
      return last;
    })();
    try {
      return await this.busy;
    } finally {
      this.busy = null;
    }
  }
}
