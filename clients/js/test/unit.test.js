// The client without a server: a scripted fetch checks what is sent, the retries, timeouts and errors.
import assert from "node:assert/strict";
import { test } from "node:test";

import { AsymfaceClient, AsymfaceError, DEFAULT_BASE_URL } from "../asymface.js";

const json = (status, body, headers = {}) =>
  new Response(JSON.stringify(body), { status, headers: { "content-type": "application/json", ...headers } });
const OK = () => json(200, { status: "ok" });
const UNAVAILABLE = () => json(503, { error: "unavailable", detail: "the hub is down" });
const REFUSED = () => Object.assign(new TypeError("fetch failed"), { cause: { code: "ECONNREFUSED" } });

/**
 * A fetch that plays `steps` in order (the last one repeats): a Response factory, or an error factory.
 * @param {Array<() => Response | Error>} steps
 */
function script(steps) {
  /** @type {{url: string, init: RequestInit}[]} */
  const calls = [];
  /** @type {typeof fetch} */
  const fetch = async (url, init = {}) => {
    calls.push({ url: String(url), init });
    const step = steps[Math.min(calls.length, steps.length) - 1]();
    if (step instanceof Error) throw step;
    return step;
  };
  return { calls, fetch };
}

/** @param {Promise<unknown>} promise */
async function rejection(promise) {
  try {
    await promise;
  } catch (error) {
    return error;
  }
  assert.fail("expected a rejection");
}

const fast = (fetch, options = {}) => new AsymfaceClient({ baseUrl: "http://faces.test", fetch, backoffMs: 0, ...options });

test("face sends the wire's body; a keyword, an array and a typed array become Emotions", async () => {
  const { calls, fetch } = script([() => json(200, { left: {}, right: {} })]);
  const client = fast(fetch);
  await client.face({ left: "sad", right: [0.8, 0.37, 0.41], both: { dv: 0.1 }, bias: 0.2, outputs: ["arkit", { target: "facs", letters: true }] });
  await client.face({ left: { vad: new Float32Array([0.5, 0, 0]), weight: 0.5 } });
  assert.equal(calls[0].url, "http://faces.test/v1/face");
  assert.equal(calls[0].init.method, "POST");
  assert.equal(/** @type {any} */ (calls[0].init.headers)["content-type"], "application/json");
  assert.deepEqual(JSON.parse(String(calls[0].init.body)), {
    left: { keyword: "sad" },
    right: { vad: [0.8, 0.37, 0.41] },
    both: { dv: 0.1 },
    bias: 0.2,
    outputs: ["arkit", { target: "facs", letters: true }],
  });
  assert.deepEqual(JSON.parse(String(calls[1].init.body)), { left: { vad: [0.5, 0, 0], weight: 0.5 } });
});

test("query forms encode sides, lists and flags; faceSvgUrl fetches nothing", async () => {
  const { calls, fetch } = script([() => json(200, { keywords: [] })]);
  const client = fast(fetch);
  await client.faceQuery({ left: "sad", right: [0.8, 0.37, 0.41], bias: -0.3, outputs: ["arkit", "facs"], speaking: true });
  await client.keywords({ prefix: "s", limit: 3 });
  await client.keyword("no such/word");
  assert.deepEqual(
    calls.map((c) => c.url),
    [
      "http://faces.test/v1/face?left=sad&right=0.8%2C0.37%2C0.41&bias=-0.3&outputs=arkit%2Cfacs&speaking=true",
      "http://faces.test/v1/keywords?prefix=s&limit=3",
      "http://faces.test/v1/keywords/no%20such%2Fword",
    ],
  );
  assert.equal(
    client.faceSvgUrl({ left: "neutral", right: "happy" }, { mirror: true, size: 64 }),
    "http://faces.test/v1/face.svg?left=neutral&right=happy&mirror=true&size=64",
  );
  assert.equal(calls.length, 3);
  assert.equal(new AsymfaceClient({ baseUrl: "" }).faceSvgUrl({ left: "sad" }), "/v1/face.svg?left=sad");
  assert.equal(new AsymfaceClient().baseUrl, DEFAULT_BASE_URL);
  assert.equal(DEFAULT_BASE_URL, "http://127.0.0.1:8000");
});

test("503 twice then 200 succeeds on the third attempt", async () => {
  const { calls, fetch } = script([UNAVAILABLE, UNAVAILABLE, OK]);
  assert.deepEqual(await fast(fetch).health(), { status: "ok" });
  assert.equal(calls.length, 3);
});

test("503 on every attempt rejects with the service's error after the retries", async () => {
  const { calls, fetch } = script([UNAVAILABLE]);
  const error = await rejection(fast(fetch, { retries: 2 }).face({ left: "sad" }));
  assert.ok(error instanceof AsymfaceError);
  assert.deepEqual([error.status, error.code, error.detail], [503, "unavailable", "the hub is down"]);
  assert.equal(calls.length, 3);
});

test("network failures are retried, then reported with their cause", async () => {
  const first = script([REFUSED, REFUSED, OK]);
  assert.deepEqual(await fast(first.fetch).model(), { status: "ok" });
  assert.equal(first.calls.length, 3);
  const always = script([REFUSED]);
  const error = await rejection(fast(always.fetch, { retries: 1 }).health());
  assert.ok(error instanceof AsymfaceError);
  assert.equal(error.status, null);
  assert.equal(error.code, "network_error");
  assert.match(error.message, /failed: fetch failed \(ECONNREFUSED\) \(after 2 attempts\)$/);
  assert.equal(always.calls.length, 2);
});

test("4xx and 500 are not retried", async () => {
  for (const status of [404, 422, 500]) {
    const { calls, fetch } = script([() => json(status, { error: "x", detail: "y" }), OK]);
    assert.equal((await rejection(fast(fetch).health())).status, status);
    assert.equal(calls.length, 1);
  }
});

test("Retry-After replaces the backoff", { timeout: 10_000 }, async () => {
  const busy = () => json(503, { error: "busy", detail: "busy" }, { "retry-after": "0" });
  const { calls, fetch } = script([busy, OK]);
  // Without the header this would wait 60 s and the test would time out.
  await fast(fetch, { backoffMs: 60_000, maxDelayMs: 60_000 }).health();
  assert.equal(calls.length, 2);
});

test("readiness 503 with a status is the answer 'starting', not retried", async () => {
  const { calls, fetch } = script([() => json(503, { status: "starting", hub: { kind: "redis" } }), OK]);
  assert.equal((await fast(fetch).ready()).status, "starting");
  assert.equal(calls.length, 1);
});

/** A fetch that answers only when aborted, like a server that never replies. */
const hanging = (calls) => (url, init = {}) => {
  calls.push(url);
  return new Promise((_, reject) => init.signal?.addEventListener("abort", () => reject(init.signal?.reason)));
};

test("an attempt that gets no answer within timeoutMs rejects with code timeout", async () => {
  const calls = [];
  const error = await rejection(fast(hanging(calls), { timeoutMs: 20, retries: 1 }).health());
  assert.ok(error instanceof AsymfaceError);
  assert.equal(error.code, "timeout");
  assert.match(error.message, /within 20 ms \(after 2 attempts\)/);
  assert.equal(calls.length, 2);
});

test("the caller's abort rejects with its reason and is not retried", async () => {
  const calls = [];
  const controller = new AbortController();
  const pending = fast(hanging(calls), { timeoutMs: 60_000 }).face({ left: "sad" }, { signal: controller.signal });
  controller.abort();
  const error = await rejection(pending);
  assert.equal(/** @type {Error} */ (error).name, "AbortError");
  assert.equal(calls.length, 1);
});

test("the caller's abort also ends the wait between attempts", { timeout: 10_000 }, async () => {
  const { calls, fetch } = script([UNAVAILABLE]);
  const controller = new AbortController();
  const pending = fast(fetch, { backoffMs: 60_000, maxDelayMs: 60_000, totalMs: 120_000 }).health({ signal: controller.signal });
  while (calls.length === 0) await new Promise((resolve) => setImmediate(resolve));
  controller.abort();
  assert.equal(/** @type {Error} */ (await rejection(pending)).name, "AbortError");
  assert.equal(calls.length, 1);
});

test("answers that are not the service's are errors with the status", async () => {
  const page = script([() => new Response("<html>Bad Gateway</html>", { status: 502, statusText: "Bad Gateway" })]);
  const error = await rejection(fast(page.fetch).health());
  assert.ok(error instanceof AsymfaceError);
  assert.deepEqual([error.status, error.code], [502, "http_502"]);
  assert.equal(error.message, "HTTP 502 Bad Gateway: <html>Bad Gateway</html>");
  const html = script([() => new Response("<html>login</html>", { status: 200 })]);
  assert.equal((await rejection(fast(html.fetch).model())).code, "unexpected_response");
  const notSvg = script([() => json(200, { left: {} })]);
  assert.equal((await rejection(fast(notSvg.fetch).faceSvg({ left: "sad" }))).code, "unexpected_response");
});

test("AsymfaceError carries the body's fields", () => {
  const error = new AsymfaceError("unknown keyword 'sda'", { status: 404, code: "unknown_keyword", suggestions: ["sad"] });
  assert.ok(error instanceof Error);
  assert.deepEqual([error.name, error.message, error.detail, error.status, error.code, error.suggestions], [
    "AsymfaceError",
    "unknown keyword 'sda'",
    "unknown keyword 'sda'",
    404,
    "unknown_keyword",
    ["sad"],
  ]);
});

// --- the stream, over a scripted WebSocket -----------------------------------------------------------

/** A WebSocket stand-in: records what is sent; the test opens, feeds and closes it. */
class FakeSocket extends EventTarget {
  /** @type {FakeSocket[]} */
  static made = [];
  /** @param {string} url */
  constructor(url) {
    super();
    this.url = url;
    this.readyState = 0;
    this.binaryType = "blob";
    /** @type {any[]} */
    this.sent = [];
    FakeSocket.made.push(this);
  }
  /** @param {string} data */
  send(data) {
    this.sent.push(JSON.parse(data));
  }
  close() {
    this.readyState = 3;
  }
  open() {
    this.readyState = 1;
    this.dispatchEvent(new Event("open"));
  }
  /** @param {unknown} data */
  message(data) {
    this.dispatchEvent(Object.assign(new Event("message"), { data: typeof data === "string" || data instanceof ArrayBuffer ? data : JSON.stringify(data) }));
  }
  /** @param {number} code */
  closed(code, reason = "") {
    this.readyState = 3;
    this.dispatchEvent(Object.assign(new Event("close"), { code, reason }));
  }
}

/** A binary frame in the documented layout: ids' indices and their 24 floats each. */
function binaryFrame(seq, t, records, flags = 0) {
  const buffer = new ArrayBuffer(24 + 100 * records.length);
  const view = new DataView(buffer);
  view.setUint8(0, 0x41);
  view.setUint8(1, 0x46);
  view.setUint8(2, 1);
  view.setUint8(3, flags);
  view.setUint32(4, seq, true);
  view.setFloat64(8, t, true);
  view.setUint32(16, records.length, true);
  view.setUint16(20, 24, true);
  records.forEach(([index, value], i) => {
    view.setUint32(24 + 100 * i, index, true);
    for (let k = 0; k < 24; k++) view.setFloat32(28 + 100 * i + 4 * k, value + k / 100, true);
  });
  return buffer;
}

const tick = () => new Promise((resolve) => setTimeout(resolve, 5));

test("a stream says hello with the key, subscribes, and maps binary records to ids", () => {
  FakeSocket.made = [];
  const frames = [];
  const client = new AsymfaceClient({ baseUrl: "https://faces.test/api", apiKey: "reader-key-1" });
  const stream = client.stream({ avatars: ["ada", "bob"], fps: 30, changesOnly: true, WebSocket: /** @type {any} */ (FakeSocket), onFrame: (f) => frames.push(f) });
  const [socket] = FakeSocket.made;
  assert.equal(socket.url, "wss://faces.test/api/v1/stream");
  assert.equal(socket.binaryType, "arraybuffer");
  socket.open();
  assert.deepEqual(socket.sent, [
    { type: "hello", fps: 30, encoding: "binary", changes_only: true, key: "reader-key-1" },
    { type: "subscribe", avatars: ["ada", "bob"] },
  ]);
  socket.message({ type: "ready" });
  socket.message({ type: "subscribed", avatars: ["ada", "bob"] });
  socket.message(binaryFrame(0, 5.5, [[0, 0.5], [1, -0.5]]));
  socket.message(binaryFrame(1, 5.6, [[1, 0.25]], 1));
  assert.deepEqual(frames.map((f) => [f.seq, f.t, f.changesOnly, f.ids]), [[0, 5.5, false, ["ada", "bob"]], [1, 5.6, true, ["bob"]]]);
  assert.equal(frames[0].avatars.get("bob")[0], -0.5);
  assert.equal(frames[1].avatars.get("bob")[23], Math.fround(0.25 + 0.23));
  stream.subscribe(["cy", "ada"]);
  stream.unsubscribe(["bob"]);
  assert.deepEqual(socket.sent.slice(2), [{ type: "subscribe", avatars: ["cy"] }, { type: "unsubscribe", avatars: ["bob"] }]);
  stream.close();
});

test("a stream says push: false in its hello only when asked to keep frames on the grid", () => {
  FakeSocket.made = [];
  const stream = new AsymfaceClient({ baseUrl: "http://faces.test" }).stream({ avatars: ["ada"], push: false, WebSocket: /** @type {any} */ (FakeSocket) });
  FakeSocket.made[0].open();
  assert.deepEqual(FakeSocket.made[0].sent[0], { type: "hello", fps: 60, encoding: "binary", push: false });
  stream.close();
});

test("after a restart the stream reconnects, says hello and subscribes again", async () => {
  FakeSocket.made = [];
  const stream = new AsymfaceClient({ baseUrl: "http://faces.test" }).stream({ avatars: ["ada"], backoffMs: 1, WebSocket: /** @type {any} */ (FakeSocket) });
  FakeSocket.made[0].open();
  FakeSocket.made[0].message({ type: "ready" });
  FakeSocket.made[0].closed(1012, "service restart");
  await tick();
  assert.equal(FakeSocket.made.length, 2);
  FakeSocket.made[1].dispatchEvent(new Event("error")); // Node 20: an error and no close
  await tick();
  assert.equal(FakeSocket.made.length, 3);
  FakeSocket.made[2].open();
  assert.deepEqual(FakeSocket.made[2].sent, [{ type: "hello", fps: 60, encoding: "binary" }, { type: "subscribe", avatars: ["ada"] }]);
  assert.equal(stream.connections, 2);
  FakeSocket.made[0].message({ type: "subscribed", avatars: ["stale"] }); // an old socket is not listened to
  assert.deepEqual(stream.avatars, []);
  stream.close();
  assert.equal(await stream.finished, null);
});

test("a close the service would repeat ends the stream with its code; 1000 ends it quietly", async () => {
  FakeSocket.made = [];
  const errors = [];
  const keyless = new AsymfaceClient().stream({ WebSocket: /** @type {any} */ (FakeSocket), onError: (e) => errors.push(e) });
  FakeSocket.made[0].closed(1008, "unauthorized: the first message must be a hello with a read key");
  const error = await keyless.finished;
  assert.ok(error instanceof AsymfaceError && error.code === "stream_closed" && /unauthorized/.test(error.message));
  assert.equal(/** @type {any} */ (error).closeCode, 1008);
  assert.deepEqual(errors, [error]);
  assert.equal(FakeSocket.made.length, 1);
  const idle = new AsymfaceClient().stream({ WebSocket: /** @type {any} */ (FakeSocket) });
  FakeSocket.made[1].closed(1000, "idle timeout");
  assert.equal(await idle.finished, null);
  assert.ok(idle.closed);
});

test("service errors go to onError and the stream goes on; JSON frames are changes only after the first", () => {
  FakeSocket.made = [];
  const errors = [];
  const frames = [];
  const stream = new AsymfaceClient().stream({ avatars: ["ada"], encoding: "json", changesOnly: true, WebSocket: /** @type {any} */ (FakeSocket), onError: (e) => errors.push(e), onFrame: (f) => frames.push(f) });
  const [socket] = FakeSocket.made;
  socket.open();
  socket.message({ type: "error", error: "unknown_keyword", detail: "unknown keyword 'glee'", suggestions: ["glad"] });
  assert.deepEqual([errors[0].code, errors[0].suggestions, errors[0].status], ["unknown_keyword", ["glad"], null]);
  const face = { left: Array(12).fill(0.5), right: Array(12).fill(-0.5) };
  socket.message({ type: "subscribed", avatars: ["ada"] });
  socket.message({ type: "frame", seq: 0, t: 1, skipped: 0, avatars: { ada: face } });
  socket.message({ type: "frame", seq: 1, t: 2, skipped: 3, avatars: { ada: face } });
  assert.deepEqual(frames.map((f) => [f.changesOnly, f.skipped]), [[false, 0], [true, 3]]);
  assert.ok(frames[0].fpa instanceof Float64Array && frames[0].avatars.get("ada")[12] === -0.5);
  assert.ok(!stream.closed);
  stream.close();
  assert.throws(() => new AsymfaceClient().stream({ fps: 0, WebSocket: /** @type {any} */ (FakeSocket) }), RangeError);
  assert.throws(() => new AsymfaceClient().stream({ avatars: ["a b"], WebSocket: /** @type {any} */ (FakeSocket) }), /avatars\[0\]/);
});

test("avatar handles and avatars() send the wire's requests", async () => {
  const { calls, fetch } = script([() => json(200, {}), () => json(200, {}), () => json(200, {}), () => new Response(null, { status: 204 }), () => json(200, { avatars: [], next: null, count: 0 })]);
  const client = fast(fetch, { apiKey: "writer-key-1" });
  const ada = client.avatar("ada.1");
  await ada.set({ left: "sad", right: [0.8, 0.37, 0.41], transition_s: 2, ease: "linear" });
  await ada.play({ left: [{ t: 0, emotion: { keyword: "sad" } }] }, { loop: true });
  await ada.get({ at: 12.5 });
  assert.equal(await ada.delete(), undefined);
  await client.avatars({ prefix: "a", limit: 5 });
  assert.deepEqual(calls.map((c) => [c.init.method, c.url]), [
    ["PUT", "http://faces.test/v1/avatars/ada.1"],
    ["PUT", "http://faces.test/v1/avatars/ada.1/flow"],
    ["GET", "http://faces.test/v1/avatars/ada.1?at=12.5"],
    ["DELETE", "http://faces.test/v1/avatars/ada.1"],
    ["GET", "http://faces.test/v1/avatars?prefix=a&limit=5"],
  ]);
  assert.deepEqual(JSON.parse(String(calls[0].init.body)), { left: { keyword: "sad" }, right: { vad: [0.8, 0.37, 0.41] }, transition_s: 2, ease: "linear" });
  assert.deepEqual(JSON.parse(String(calls[1].init.body)), { flow: { left: [{ t: 0, emotion: { keyword: "sad" } }] }, loop: true });
  assert.equal(/** @type {any} */ (calls[0].init.headers).authorization, "Bearer writer-key-1");
});

// --- writes: a 503 means "unknown", and PUT and DELETE are retried as the idempotent calls they are ---

const HUB_DOWN = () => json(503, { error: "hub_unavailable", detail: "the avatar store is down" }, { "retry-after": "0" });
const GONE = () => json(404, { error: "unknown_avatar", detail: "no live avatar 'a'" });
const FACE = () => json(200, { id: "a", rev: 7 });
const RESET = () => Object.assign(new TypeError("fetch failed"), { cause: { code: "ECONNRESET" } });

test("set and play are retried after hub_unavailable with the same body", async () => {
  const { calls, fetch } = script([HUB_DOWN, HUB_DOWN, FACE, HUB_DOWN, FACE]);
  const avatar = fast(fetch, { backoffMs: 60_000, maxDelayMs: 60_000 }).avatar("a");
  assert.equal((await avatar.set({ left: "sad" })).rev, 7);
  assert.equal((await avatar.play({ left: [{ t: 0, emotion: { keyword: "sad" } }] })).rev, 7);
  assert.deepEqual(
    calls.map((c) => `${c.init.method} ${new URL(c.url).pathname}`),
    [...Array(3).fill("PUT /v1/avatars/a"), ...Array(2).fill("PUT /v1/avatars/a/flow")],
  );
  assert.equal(calls[0].init.body, calls[2].init.body);
});

test("a delete retried after a 503 or a lost answer takes 404 as gone", async () => {
  for (const first of [HUB_DOWN, RESET]) {
    const { calls, fetch } = script([first, GONE]);
    assert.equal(await fast(fetch).avatar("a").delete(), undefined);
    assert.deepEqual(calls.map((c) => c.init.method), ["DELETE", "DELETE"]);
  }
});

test("a delete's 404 is an error on the first attempt, after a refused connection, and for a get", async () => {
  for (const steps of [[GONE], [REFUSED, GONE]]) {
    const { fetch } = script(steps);
    assert.equal((await rejection(fast(fetch).avatar("a").delete())).code, "unknown_avatar");
  }
  const { fetch } = script([HUB_DOWN, GONE]);
  assert.equal((await rejection(fast(fetch).avatar("a").get())).status, 404);
});

test("no retry starts after totalMs, whatever the count", async () => {
  const { calls, fetch } = script([UNAVAILABLE]);
  const client = fast(fetch, { retries: 1000, backoffMs: 50, maxDelayMs: 50, totalMs: 300 });
  assert.equal((await rejection(client.avatar("a").set({ left: "sad" }))).status, 503);
  assert.ok(calls.length >= 2 && calls.length <= 14, `${calls.length} attempts`);
});
