// avatars.putMany (PUT /v1/avatars) and avatars() against a real server, started here.
import assert from "node:assert/strict";
import { after, before, test } from "node:test";

import { AsymfaceClient, AsymfaceError } from "../asymface.js";
import { startServer } from "./server.js";

/** @type {AsymfaceClient} */
let client;
/** @type {() => Promise<void>} */
let stopServer = async () => {};

before(async () => {
  const server = await startServer();
  stopServer = server.stop;
  client = new AsymfaceClient({ baseUrl: server.base });
});

after(() => stopServer());

test("putMany writes every avatar in one write, each as set writes it", async () => {
  const prefix = `many-${process.pid}`;
  const targets = {
    [`${prefix}-a`]: { left: "happy", transition_s: 0 },
    [`${prefix}-b`]: { left: [0.2, -0.4, 0.6], right: "sad", bias: 0.3, transition_s: 0 },
  };
  const written = await client.avatars.putMany(targets);
  assert.equal(written.count, 2);
  assert.deepEqual(Object.keys(written.avatars), Object.keys(targets));
  assert.equal(new Set(Object.values(written.avatars).map((w) => w.rev)).size, 1);
  const single = await client.avatar(`one-${process.pid}`).set({ left: [0.2, -0.4, 0.6], right: "sad", bias: 0.3, transition_s: 0 });
  const bulk = await client.avatar(`${prefix}-b`).get({ at: single.t + 1 });
  const one = await client.avatar(`one-${process.pid}`).get({ at: single.t + 1 });
  assert.deepEqual([bulk.left.fpa, bulk.right.fpa], [one.left.fpa, one.right.fpa]);
  const page = await client.avatars({ prefix });
  assert.deepEqual(page.avatars.map((a) => a.id), Object.keys(targets));
});

test("putMany with one bad target rejects naming it and writes nothing", async () => {
  const prefix = `bad-${process.pid}`;
  let error;
  try {
    await client.avatars.putMany({ [`${prefix}-ok`]: { left: "happy" }, [`${prefix}-no`]: { left: [0, 0, 3] } });
  } catch (caught) {
    error = caught;
  }
  assert.ok(error instanceof AsymfaceError && error.status === 422, `${error}`);
  assert.match(error.message, new RegExp(`avatars\\.${prefix}-no\\.left\\.vad\\[2\\]`));
  assert.equal((await client.avatars({ prefix })).avatars.length, 0);
});
