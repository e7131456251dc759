// A real asymface server for the tests: `python -m asymface serve` on 127.0.0.1, started and stopped here.
import { spawn } from "node:child_process";
import { createServer } from "node:net";
import path from "node:path";
import { after, before } from "node:test";
import { fileURLToPath } from "node:url";

import { AsymfaceClient } from "../asymface.js";

export const PACKAGE = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "..");
export const PYTHON = process.env.ASYMFACE_PYTHON || path.resolve(PACKAGE, "../../.venv/bin/python");
const SERVICE = path.resolve(PACKAGE, "../../service");
const START_TIMEOUT_MS = 30_000;
const STOP_TIMEOUT_MS = 10_000;

/** @returns {Promise<number>} a port nothing listens on right now */
export function freePort() {
  return new Promise((resolve, reject) => {
    const server = createServer();
    server.once("error", reject);
    server.listen(0, "127.0.0.1", () => {
      const { port } = /** @type {import("node:net").AddressInfo} */ (server.address());
      server.close(() => resolve(port));
    });
  });
}

/**
 * Start the service and wait until /healthz answers (at most START_TIMEOUT_MS).
 * @param {{port?: number, env?: Record<string, string>}} [options]
 * @returns {Promise<{base: string, port: number, stop: () => Promise<void>}>}
 */
export async function startServer({ port, env = {} } = {}) {
  port ??= await freePort();
  let output = "";
  const pythonPath = [SERVICE, process.env.PYTHONPATH].filter(Boolean).join(path.delimiter);
  const proc = spawn(PYTHON, ["-m", "asymface", "serve"], {
    env: {
      ...process.env,
      PYTHONPATH: pythonPath,
      ASYMFACE_HOST: "127.0.0.1",
      ASYMFACE_PORT: String(port),
      ASYMFACE_LOG_LEVEL: "warning",
      ...env,
    },
    stdio: ["ignore", "pipe", "pipe"],
  });
  proc.stdout?.on("data", (chunk) => (output += chunk));
  proc.stderr?.on("data", (chunk) => (output += chunk));
  const exited = new Promise((_, reject) => {
    proc.once("error", (err) => reject(new Error(`cannot start ${PYTHON}: ${err.message}`)));
    proc.once("exit", (code) => reject(new Error(`the server exited with ${code}:\n${output}`)));
  });
  exited.catch(() => {}); // after a successful start, the exit is the stop's, not a failure
  const base = `http://127.0.0.1:${port}`;

  async function stop() {
    if (proc.exitCode !== null || proc.signalCode !== null) return;
    const gone = new Promise((resolve) => proc.once("exit", resolve));
    proc.kill("SIGTERM");
    const timer = setTimeout(() => proc.kill("SIGKILL"), STOP_TIMEOUT_MS);
    await gone;
    clearTimeout(timer);
  }

  const deadline = Date.now() + START_TIMEOUT_MS;
  const ready = (async () => {
    while (Date.now() < deadline) {
      try {
        if ((await fetch(`${base}/healthz`, { signal: AbortSignal.timeout(1000) })).ok) return;
      } catch {
        // not listening yet
      }
      await new Promise((resolve) => setTimeout(resolve, 100));
    }
    throw new Error(`the server did not answer /healthz within ${START_TIMEOUT_MS} ms:\n${output}`);
  })();
  try {
    await Promise.race([ready, exited]);
  } catch (error) {
    await stop();
    throw error;
  }
  return { base, port, stop };
}

/**
 * One server for a whole test file, registered with node:test: started before the file's first test, stopped
 * after its last. The returned object's `client` (an AsymfaceClient of that server) is set by the time a test runs.
 * @param {{port?: number, env?: Record<string, string>}} [options] as for startServer
 * @returns {{client: AsymfaceClient}}
 */
export function useServer(options) {
  const server = { client: /** @type {AsymfaceClient} */ (/** @type {unknown} */ (undefined)) };
  /** @type {() => Promise<void>} */
  let stop = async () => {};
  before(async () => {
    const started = await startServer(options);
    stop = started.stop;
    server.client = new AsymfaceClient({ baseUrl: started.base });
  });
  after(() => stop());
  return server;
}
