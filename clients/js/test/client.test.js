// The client against a real server: `python -m asymface serve` on a free 127.0.0.1 port, started here.
import assert from "node:assert/strict";
import path from "node:path";
import { test } from "node:test";

import { AsymfaceClient, AsymfaceError } from "../asymface.js";
import { PACKAGE, freePort, useServer } from "./server.js";

const HAPPY = [0.8, 0.37, 0.41];

const server = useServer();

/**
 * @param {Promise<unknown>} promise
 * @returns {Promise<AsymfaceError>}
 */
async function rejection(promise) {
  try {
    await promise;
  } catch (error) {
    assert.ok(error instanceof AsymfaceError, `expected an AsymfaceError, got ${error}`);
    return error;
  }
  assert.fail("expected a rejection");
}

test("a smirk lifts the right lip corner above the left", async () => {
  const face = await server.client.face({ left: "neutral", right: "happy", bias: -0.3 });
  assert.deepEqual(face.right.vad, HAPPY);
  assert.equal(face.left.fpa.length, 12);
  assert.ok(face.right.fpa[6] > face.left.fpa[6]);
  assert.equal(face.right.fpa[6], 0.697004); // the README's curl answer
});

test("faceQuery gives the same face as face", async () => {
  const params = { left: "sad", right: HAPPY, bias: 0.2, inter_face: 0.1, symmetric_source: "mean", outputs: ["arkit"], speaking: true };
  const got = await server.client.faceQuery(/** @type {any} */ (params));
  assert.deepEqual(got, await server.client.face(/** @type {any} */ (params)));
  assert.deepEqual(Object.keys(got.outputs ?? {}), ["arkit"]);
});

test("a side may be a typed array or a wire Emotion with edits", async () => {
  const typed = await server.client.face({ left: new Float64Array(HAPPY) });
  assert.deepEqual(typed, await server.client.face({ left: "happy" }));
  const edited = await server.client.face({ left: { keyword: "sad", weight: 0.1 } });
  assert.deepEqual(edited.left, edited.right);
  assert.ok(Math.abs(edited.left.vad[0] - -0.85 * 1.1) < 1e-6);
});

test("an unknown keyword rejects with the suggestions", async () => {
  const error = await rejection(server.client.keyword("hapy"));
  assert.equal(error.status, 404);
  assert.equal(error.code, "unknown_keyword");
  assert.deepEqual(error.suggestions, ["happy"]);
  assert.equal(error.message, "unknown keyword 'hapy' (did you mean 'happy'?)");
  assert.equal((await rejection(server.client.face({ left: "neutral", right: "glee" }))).code, "unknown_keyword");
});

test("an out-of-range value rejects naming the field", async () => {
  const error = await rejection(server.client.face({ left: "sad", bias: 1.5 }));
  assert.equal(error.status, 422);
  assert.equal(error.code, "invalid_request");
  assert.match(error.detail, /^bias: .*got 1\.5$/);
  assert.deepEqual(error.suggestions, []);
});

test("faceSvg draws an SVG of the requested size; the GET forms draw the same", async () => {
  const svg = await server.client.faceSvg({ left: "neutral", right: "happy", bias: -0.3 }, { size: 64 });
  assert.ok(svg.startsWith("<svg") && svg.trimEnd().endsWith("</svg>"));
  assert.match(svg, /width="64"/);
  assert.notEqual(await server.client.faceSvg({ left: "neutral", right: "happy", bias: -0.3 }, { size: 64, mirror: true }), svg);
  const params = { left: "neutral", right: "happy", bias: -0.3 };
  assert.equal(await server.client.faceSvgQuery(params, { size: 64 }), svg);
  assert.equal(await (await fetch(server.client.faceSvgUrl(params, { size: 64 }))).text(), svg);
});

test("keywords by prefix and limit, and one keyword", async () => {
  assert.deepEqual((await server.client.keywords({ prefix: "s" })).map((k) => k.keyword), ["sad", "shy", "surprised"]);
  assert.deepEqual((await server.client.keywords({ limit: 2 })).map((k) => k.keyword), ["afraid", "angry"]);
  assert.deepEqual(await server.client.keyword("happy"), { keyword: "happy", vad: HAPPY, source: "paper" });
});

test("fitting Table 1 per axis gives back the published beta", async () => {
  const [model, samples] = await Promise.all([server.client.model(), server.client.samples()]);
  assert.equal(model.parts.length, 12);
  assert.deepEqual(model.parts.filter((p) => p.asymmetric).map((p) => p.id), [1, 2, 3, 7, 8]);
  assert.equal(samples.length, 18);
  const fitted = await server.client.fit(samples);
  for (const axis of /** @type {const} */ (["valence", "arousal", "dominance"])) {
    fitted.beta[axis].forEach((b, i) => assert.ok(Math.abs(b - model.beta[axis][i]) <= 0.022, `${axis}[${i}]`));
  }
  assert.equal(fitted.residual_rms.length, 12);
  assert.equal((await rejection(server.client.fit(samples.slice(0, 2)))).status, 422);
});

test("health and readiness", async () => {
  const health = await server.client.health();
  assert.equal(health.status, "ok");
  assert.match(health.version, /^\d+\.\d+\.\d+/);
  assert.equal((await server.client.ready()).status, "ready");
});

test("no server at the address rejects with a network error after the retries", async () => {
  const nobody = new AsymfaceClient({ baseUrl: `http://127.0.0.1:${await freePort()}`, retries: 1, backoffMs: 1 });
  const error = await rejection(nobody.health());
  assert.equal(error.status, null);
  assert.equal(error.code, "network_error");
  assert.match(error.message, /after 2 attempts/);
});

test("the README's first snippet prints what its comment says", async () => {
  const { readFile } = await import("node:fs/promises");
  const readme = await readFile(path.join(PACKAGE, "README.md"), "utf8");
  const blocks = [...readme.matchAll(/```js\n([\s\S]*?)```/g)].map((m) => m[1]);
  assert.equal(blocks.length, 2); // the second, the stream's, runs in stream.test.js
  const lines = blocks[0].trim().split("\n").filter((line) => line.trim());
  assert.equal(lines.length, 4); // with the blank line after the import, the five lines of the snippet
  assert.match(lines[0], /^import \{ AsymfaceClient \} from "\.\/asymface\.js";$/);
  const body = lines.slice(1).join("\n").replace("http://127.0.0.1:8000", server.client.baseUrl);
  const printed = [];
  const AsyncFunction = Object.getPrototypeOf(async () => {}).constructor;
  await new AsyncFunction("AsymfaceClient", "console", body)(AsymfaceClient, { log: (...args) => printed.push(args) });
  assert.deepEqual(printed, [[true]]);
});

test("an avatar keeps its layering and get adds rig outputs", async () => {
  const ada = server.client.avatar(`layer-${process.pid}`);
  await ada.set({ left: "neutral", right: "happy", bias: -0.3, transition_s: 0, regions: { mouth: 0 } });
  const quiet = await ada.get({ outputs: ["arkit", "facs"] });
  assert.deepEqual(Object.keys(quiet.outputs).sort(), ["arkit", "facs"]);
  assert.equal(quiet.outputs.arkit.mouthSmileRight, 0);
  assert.ok(quiet.outputs.arkit.browOuterUpRight > 0);
  await ada.set({ left: "neutral", right: "happy", bias: -0.3, transition_s: 0, regions: {} });
  const loud = await ada.get({ outputs: ["arkit"] });
  assert.ok(loud.outputs.arkit.mouthSmileRight > 0.3);
  await ada.delete();
});
