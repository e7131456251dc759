// avatars.putMany (PUT /v1/avatars) and avatars() against a real server, started here.
import assert from "node:assert/strict";
import { test } from "node:test";

import { AsymfaceError } from "../asymface.js";
import { useServer } from "./server.js";

const server = useServer();

test("putMany writes every avatar in one write, each as set writes it", async () => {
  const prefix = `many-${process.pid}`;
  const targets = {
    [`${prefix}-a`]: { left: "happy", transition_s: 0 },
    [`${prefix}-b`]: { left: [0.2, -0.4, 0.6], right: "sad", bias: 0.3, transition_s: 0 },
  };
  const written = await server.client.avatars.putMany(targets);
  assert.equal(written.count, 2);
  assert.deepEqual(Object.keys(written.avatars), Object.keys(targets));
  assert.equal(new Set(Object.values(written.avatars).map((w) => w.rev)).size, 1);
  const single = await server.client.avatar(`one-${process.pid}`).set({ left: [0.2, -0.4, 0.6], right: "sad", bias: 0.3, transition_s: 0 });
  const bulk = await server.client.avatar(`${prefix}-b`).get({ at: single.t + 1 });
  const one = await server.client.avatar(`one-${process.pid}`).get({ at: single.t + 1 });
  assert.deepEqual([bulk.left.fpa, bulk.right.fpa], [one.left.fpa, one.right.fpa]);
  const page = await server.client.avatars({ prefix });
  assert.deepEqual(page.avatars.map((a) => a.id), Object.keys(targets));
});

test("putMany with one bad target rejects naming it and writes nothing", async () => {
  const prefix = `bad-${process.pid}`;
  let error;
  try {
    await server.client.avatars.putMany({ [`${prefix}-ok`]: { left: "happy" }, [`${prefix}-no`]: { left: [0, 0, 3] } });
  } catch (caught) {
    error = caught;
  }
  assert.ok(error instanceof AsymfaceError && error.status === 422, `${error}`);
  assert.match(error.message, new RegExp(`avatars\\.${prefix}-no\\.left\\.vad\\[2\\]`));
  assert.equal((await server.client.avatars({ prefix })).avatars.length, 0);
});
