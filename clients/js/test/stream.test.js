// The stream, live avatars and float32 renders against real servers (`python -m asymface serve`), including
// a reconnect after a server restart on the same port. Node 20 needs --experimental-websocket.
import assert from "node:assert/strict";
import { execFile } from "node:child_process";
import { readFile } from "node:fs/promises";
import path from "node:path";
import { test } from "node:test";
import { promisify } from "node:util";

import { AsymfaceClient, AsymfaceError, decodeFrame } from "../asymface.js";
import { PACKAGE, PYTHON, freePort, startServer, useServer } from "./server.js";

const FRAME_TIMEOUT_MS = 10_000;
const RECONNECT_TIMEOUT_MS = 40_000;
const RIGHT_LIP = 12 + 6; // the right side's FPA7 in a frame's 24 floats
const LOOP = { left: [{ t: 0, emotion: { keyword: "sad" } }, { t: 0.7, emotion: { keyword: "happy" } }], loop: true };
const KEYS = { ASYMFACE_API_KEYS: "read:reader-key-1,write:writer-key-1" };

assert.equal(typeof globalThis.WebSocket, "function", "no global WebSocket: run node with --experimental-websocket");

const server = useServer();

let counter = 0;
/** @param {string} prefix */
const fresh = (prefix) => `${prefix}-${process.pid}-${++counter}`;

/**
 * Frames as they come, to be awaited one by one (each within a bound), with the connection they came on.
 * @param {() => number} [connections]
 */
function frameQueue(connections = () => 0) {
  /** @type {{frame: any, connection: number}[]} */
  const frames = [];
  /** @type {AsymfaceError[]} */
  const errors = [];
  /** @type {(() => void)[]} */
  let waiting = [];
  const wake = () => {
    const all = waiting;
    waiting = [];
    all.forEach((resolve) => resolve());
  };
  return {
    frames,
    errors,
    /** @param {any} frame */
    onFrame(frame) {
      frames.push({ frame, connection: connections() });
      wake();
    },
    /** @param {AsymfaceError} error */
    onError(error) {
      errors.push(error);
      wake();
    },
    /**
     * Wait until `condition()` holds, at most `timeoutMs`.
     * @param {() => boolean} condition
     * @param {string} what
     */
    async until(condition, what, timeoutMs = FRAME_TIMEOUT_MS) {
      const deadline = Date.now() + timeoutMs;
      while (!condition()) {
        const left = deadline - Date.now();
        assert.ok(left > 0, `${what} did not happen within ${timeoutMs} ms`);
        await new Promise((resolve) => {
          const timer = setTimeout(resolve, Math.min(left, 200));
          waiting.push(() => {
            clearTimeout(timer);
            resolve(undefined);
          });
        });
      }
    },
  };
}

/**
 * @param {ArrayLike<number>} got
 * @param {ArrayLike<number>} want
 * @param {number} tolerance
 * @param {string} what
 */
function near(got, want, tolerance, what) {
  assert.equal(got.length, want.length, what);
  for (let i = 0; i < want.length; i++) assert.ok(Math.abs(got[i] - want[i]) <= tolerance, `${what}[${i}]: ${got[i]} vs ${want[i]}`);
}

test("decodeFrame reads what the service's own encoder writes", async () => {
  const script = [
    "import json, sys, numpy as np",
    "from asymface.stream import frames",
    "fpa = np.random.default_rng(3).uniform(-1, 1, size=(3, 2, 12))",
    "full = frames.encode_binary(41, 1797000000.125, np.arange(3), fpa, skipped=2)",
    "part = frames.encode_binary(42, 1797000000.25, np.array([2]), fpa[2:], flags=frames.FLAG_CHANGES_ONLY)",
    "f32 = fpa.astype(np.float32).astype(float).reshape(3, 24).tolist()",
    "json.dump({'full': full.hex(), 'part': part.hex(), 'fpa': f32}, sys.stdout)",
  ].join("\n");
  const env = { ...process.env, PYTHONPATH: [path.resolve(PACKAGE, "../../service"), process.env.PYTHONPATH].filter(Boolean).join(path.delimiter) };
  const { stdout } = await promisify(execFile)(PYTHON, ["-c", script], { env, timeout: 30_000 });
  const encoded = JSON.parse(stdout);
  const ids = ["ada", "bob", "cy"];
  const full = decodeFrame(new Uint8Array(Buffer.from(encoded.full, "hex")), ids);
  assert.deepEqual([full.seq, full.t, full.skipped, full.changesOnly], [41, 1797000000.125, 2, false]);
  assert.deepEqual(full.ids, ids);
  assert.ok(full.fpa instanceof Float32Array && full.fpa.length === 72);
  ids.forEach((id, i) => assert.deepEqual(Array.from(/** @type {Float32Array} */ (full.avatars.get(id))), encoded.fpa[i]));
  const part = decodeFrame(new Uint8Array(Buffer.from(encoded.part, "hex")).buffer, ids);
  assert.deepEqual([part.seq, part.changesOnly, part.ids], [42, true, ["cy"]]);
  assert.deepEqual(Array.from(/** @type {Float32Array} */ (part.avatars.get("cy"))), encoded.fpa[2]);
  assert.throws(() => decodeFrame(new Uint8Array(10), ids), /24-byte header/);
  assert.throws(() => decodeFrame(Buffer.from(encoded.full, "hex").subarray(0, 100), ids), /need 324 bytes/);
  assert.throws(() => decodeFrame(Buffer.from(encoded.part, "hex"), ["ada"]), /index 2/);
});

for (const encoding of /** @type {const} */ (["binary", "json"])) {
  test(`${encoding} frames decode to the faces GET returns at their t`, async () => {
    const names = [fresh("enc-a"), fresh("enc-b")];
    await server.client.avatar(names[0]).play(LOOP);
    await server.client.avatar(names[1]).set({ left: "angry", right: "relaxed", bias: 0.4, transition_s: 0 });
    const queue = frameQueue();
    const stream = server.client.stream({ avatars: names, fps: 30, encoding, WebSocket: globalThis.WebSocket, ...queue });
    try {
      await queue.until(() => queue.frames.length >= 12, "12 frames");
    } finally {
      stream.close();
    }
    assert.equal(await stream.finished, null);
    const tolerance = encoding === "binary" ? 1e-6 : 1e-12; // float32 rounding; JSON carries float64
    for (const { frame } of queue.frames.slice(0, 12)) {
      assert.deepEqual(frame.ids, names);
      assert.ok(frame.fpa instanceof (encoding === "binary" ? Float32Array : Float64Array));
      for (const id of names) {
        const face = await server.client.avatar(id).get({ at: frame.t });
        const floats = frame.avatars.get(id);
        near(floats.subarray(0, 12), face.left.fpa, tolerance, `${id} left`);
        near(floats.subarray(12), face.right.fpa, tolerance, `${id} right`);
      }
    }
    assert.ok(new Set(queue.frames.map(({ frame }) => frame.avatars.get(names[0])[RIGHT_LIP])).size > 5, "the flow moves");
    assert.deepEqual(queue.errors, []);
  });
}

test("frames move smoothly and monotonically to a new target", async () => {
  const name = fresh("smooth");
  const avatar = server.client.avatar(name);
  await avatar.set({ left: "neutral", transition_s: 0 });
  const queue = frameQueue();
  const stream = server.client.stream({ avatars: [name], fps: 60, ...queue });
  let target;
  try {
    await queue.until(() => queue.frames.length > 0, "a first frame");
    target = await avatar.set({ left: "happy", transition_s: 1 });
    const end = /** @type {number} */ (target.until) + 0.2;
    await queue.until(() => queue.frames.at(-1).frame.t >= end, "the end of the transition");
  } finally {
    stream.close();
  }
  const frames = queue.frames.map(({ frame }) => frame);
  const lips = frames.map((f) => f.avatars.get(name)[RIGHT_LIP]);
  const rested = lips.at(-1);
  assert.ok(rested > 0.3);
  for (let i = 1; i < frames.length; i++) {
    const step = lips[i] - lips[i - 1];
    assert.ok(step >= -1e-6, `frame ${i} went back`);
    // smoothstep's steepest slope is 1.5 per transition: no step goes further than that over its dt
    assert.ok(step <= 1.5 * rested * (frames[i].t - frames[i - 1].t) * 1.1 + 1e-5, `frame ${i} jumped`);
  }
  assert.ok(lips.filter((v) => v > 0 && v < rested).length >= 5, "too few frames on the way");
});

test("subscribe and unsubscribe change a live stream", async () => {
  const [a, b] = [fresh("sub-a"), fresh("sub-b")];
  const queue = frameQueue();
  const stream = server.client.stream({ avatars: [a], fps: 30, ...queue });
  try {
    await queue.until(() => queue.frames.length > 0, "a first frame");
    assert.deepEqual(queue.frames[0].frame.ids, [a]);
    stream.subscribe([b]);
    await queue.until(() => queue.frames.at(-1).frame.ids.length === 2, "frames of a and b");
    assert.deepEqual(stream.avatars, [a, b]);
    stream.unsubscribe([a]);
    await queue.until(() => queue.frames.at(-1).frame.ids[0] === b && queue.frames.at(-1).frame.ids.length === 1, "frames of b alone");
    assert.deepEqual([stream.avatars, stream.wanted], [[b], [b]]);
    assert.throws(() => stream.subscribe(["self"]), /'self'/);
  } finally {
    stream.close();
  }
});

test("the stream resumes by itself after a server restart on the same port", { timeout: 120_000 }, async () => {
  const port = await freePort();
  let restarting = await startServer({ port });
  try {
    const local = new AsymfaceClient({ baseUrl: restarting.base });
    const name = fresh("restart");
    await local.avatar(name).set({ left: "happy", transition_s: 0 });
    /** @type {import("../asymface.js").AsymfaceStream} */
    let stream;
    const queue = frameQueue(() => stream.connections);
    stream = local.stream({ avatars: [name], fps: 30, ...queue });
    try {
      const lip = (/** @type {any} */ f) => f.frame.avatars.get(name)[RIGHT_LIP];
      await queue.until(() => queue.frames.some((f) => f.connection === 1 && lip(f) > 0.3), "happy frames");
      await restarting.stop(); // uvicorn closes the stream with 1012, then nobody listens for a while
      restarting = await startServer({ port });
      await queue.until(() => queue.frames.some((f) => f.connection === 2), "a frame after the restart", RECONNECT_TIMEOUT_MS);
      // The new server's memory hub starts empty: neutral until written again, on the same subscription.
      assert.equal(lip(queue.frames.find((f) => f.connection === 2)), 0);
      assert.deepEqual(stream.avatars, [name]);
      await local.avatar(name).set({ left: "happy", transition_s: 0 });
      await queue.until(() => queue.frames.some((f) => f.connection === 2 && lip(f) > 0.3), "the new server's face");
      assert.equal(queue.frames.find((f) => f.connection === 2).frame.seq, 0);
      assert.deepEqual(queue.errors, []);
    } finally {
      stream.close();
    }
  } finally {
    await restarting.stop();
  }
});

test("without a server the stream ends with a network error after its attempts", async () => {
  const nobody = new AsymfaceClient({ baseUrl: `http://127.0.0.1:${await freePort()}` });
  const errors = [];
  const stream = nobody.stream({ avatars: ["x"], retries: 2, backoffMs: 1, onError: (e) => errors.push(e) });
  const error = await Promise.race([stream.finished, new Promise((_, reject) => setTimeout(() => reject(new Error("no end")), FRAME_TIMEOUT_MS))]);
  assert.ok(error instanceof AsymfaceError);
  assert.equal(error.code, "network_error");
  assert.match(error.message, /after 3 attempts/);
  assert.deepEqual(errors, [error]);
  assert.ok(stream.closed);
});

test("keys: a stream needs a read key in its hello, writes a write key", { timeout: 60_000 }, async () => {
  const keyed = await startServer({ env: KEYS });
  try {
    const anonymous = new AsymfaceClient({ baseUrl: keyed.base }).stream({ avatars: ["x"] });
    const refused = await anonymous.finished;
    assert.equal(refused?.code, "stream_closed");
    assert.equal(/** @type {any} */ (refused).closeCode, 1008);
    const reader = new AsymfaceClient({ baseUrl: keyed.base, apiKey: "reader-key-1" });
    const queue = frameQueue();
    const stream = reader.stream({ avatars: ["x"], ...queue });
    try {
      await queue.until(() => queue.frames.length > 0, "a frame with the read key");
    } finally {
      stream.close();
    }
    await assert.rejects(reader.avatar("x").set({ left: "sad" }), (/** @type {any} */ e) => e.status === 403);
    const writer = new AsymfaceClient({ baseUrl: keyed.base, apiKey: "writer-key-1" });
    assert.equal((await writer.avatar("x").set({ left: "sad" })).id, "x");
  } finally {
    await keyed.stop();
  }
});

test("avatar handles set, play, get and delete; avatars pages; renderFlowFrames is float32", async () => {
  const name = fresh("handle");
  const avatar = server.client.avatar(name);
  const start = await avatar.set({ left: "neutral", right: "happy", bias: -0.3, transition_s: 2, ease: "linear" });
  assert.ok(start.moving && Math.abs(/** @type {number} */ (start.until) - start.t - 2) < 1e-6);
  const rested = await avatar.get({ at: start.t + 5 });
  assert.ok(!rested.moving && Math.abs(rested.right.fpa[6] - 0.697004) < 1e-6);
  const page = await server.client.avatars({ prefix: name });
  assert.deepEqual(page.avatars.map((a) => a.id), [name]);
  const played = await avatar.play({ ...LOOP, loop: false }, { loop: true, transition_s: 0 });
  assert.equal(played.until, null);
  assert.equal(await avatar.delete(), undefined);
  await assert.rejects(avatar.get(), (/** @type {any} */ e) => e.status === 404);
  const ramp = { left: [{ t: 0, emotion: { keyword: "neutral" } }, { t: 1, emotion: { keyword: "happy" } }] };
  const [baked, frames] = await Promise.all([server.client.renderFlow({ flow: ramp, fps: 4 }), server.client.renderFlowFrames({ flow: ramp, fps: 4 })]);
  assert.deepEqual([frames.count, frames.fps, frames.start, frames.fpa.length], [5, 4, 0, 5 * 24]);
  for (let k = 0; k < 5; k++) {
    near(frames.fpa.subarray(24 * k, 24 * k + 12), baked.left.fpa[k], 1e-6, `left ${k}`);
    near(frames.fpa.subarray(24 * k + 12, 24 * k + 24), baked.right.fpa[k], 1e-6, `right ${k}`);
  }
});

test("the README's stream snippet prints what its comment says", async () => {
  const readme = await readFile(path.join(PACKAGE, "README.md"), "utf8");
  const blocks = [...readme.matchAll(/```js\n([\s\S]*?)```/g)].map((m) => m[1]);
  const lines = blocks[1].trim().split("\n");
  assert.match(lines[0], /^import \{ AsymfaceClient \} from "\.\/asymface\.js";$/);
  const body = lines.slice(1).join("\n").replace("http://127.0.0.1:8000", server.client.baseUrl);
  const printed = [];
  const AsyncFunction = Object.getPrototypeOf(async () => {}).constructor;
  const run = new AsyncFunction("AsymfaceClient", "console", body)(AsymfaceClient, { log: (...args) => printed.push(args) });
  await Promise.race([run, new Promise((_, reject) => setTimeout(() => reject(new Error("the snippet did not end")), FRAME_TIMEOUT_MS))]);
  assert.deepEqual(printed, [["0.697"]]);
});
