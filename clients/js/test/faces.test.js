// client.faces: POST /v1/faces. What it sends (a scripted fetch), then against a real server: each face is face(req)'s.
import assert from "node:assert/strict";
import { test } from "node:test";

import { AsymfaceClient, AsymfaceError } from "../asymface.js";
import { useServer } from "./server.js";

const server = useServer();

const REQUESTS = [
  { left: "sad" },
  { left: "neutral", right: "happy", bias: -0.3 },
  { left: [0.1, -0.2, 0.3], right: new Float32Array([-0.5, 0.5, 0.125]), inter_face: 0.4 },
  { left: { keyword: "angry", dv: 0.2 }, both: { weight: 0.3 }, symmetric_source: "mean" },
  { left: "happy", outputs: ["arkit", { target: "facs", letters: true }], regions: { mouth: 0.5 }, speaking: true },
];

test("faces sends one body of the Emotions face would send, and answers the list", async () => {
  /** @type {{url: string, init: RequestInit}[]} */
  const calls = [];
  /** @type {typeof fetch} */
  const fetch = async (url, init = {}) => {
    calls.push({ url: String(url), init });
    const body = JSON.stringify({ faces: [{ left: { vad: [0, 0, 0] } }, { left: { vad: [1, 1, 1] } }] });
    return new Response(body, { status: 200, headers: { "content-type": "application/json" } });
  };
  const scripted = new AsymfaceClient({ baseUrl: "http://faces.test", fetch, backoffMs: 0 });
  const faces = await scripted.faces([{ left: "sad", bias: 0.2 }, { left: new Float32Array([0.5, 0, 0]) }]);
  assert.deepEqual(faces, [{ left: { vad: [0, 0, 0] } }, { left: { vad: [1, 1, 1] } }]);
  assert.equal(calls.length, 1);
  assert.equal(calls[0].url, "http://faces.test/v1/faces");
  assert.equal(calls[0].init.method, "POST");
  assert.deepEqual(JSON.parse(String(calls[0].init.body)), {
    faces: [{ left: { keyword: "sad" }, bias: 0.2 }, { left: { vad: [0.5, 0, 0] } }],
  });
});

test("each face of a batch is the face of its request alone", async () => {
  const faces = await server.client.faces(REQUESTS);
  assert.equal(faces.length, REQUESTS.length);
  for (const [i, req] of REQUESTS.entries()) assert.deepEqual(faces[i], await server.client.face(req), `faces[${i}]`);
  assert.deepEqual(Object.keys(faces[4].outputs ?? {}), ["arkit", "facs"]);
});

test("a bad element rejects naming it", async () => {
  try {
    await server.client.faces([{ left: "sad" }, { left: "sad" }, { left: [1.5, 0, 0] }]);
    assert.fail("expected a rejection");
  } catch (error) {
    assert.ok(error instanceof AsymfaceError);
    assert.equal(error.status, 422);
    assert.match(error.detail, /^faces\[2\]\.left\.vad\[0\]/);
  }
});
