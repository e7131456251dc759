// @ts-check
/**
 * asymface.js: the JavaScript client of the asymface HTTP API v1, for browsers and Node >= 20.
 * One ES module: fetch, AbortController and URLSearchParams only; no dependency, no build step.
 *
 * @example
 *   import { AsymfaceClient } from "./asymface.js";
 *   const client = new AsymfaceClient({ baseUrl: "http://127.0.0.1:8000" });
 *   const face = await client.face({ left: "neutral", right: "happy", bias: -0.3 });
 *   console.log(face.right.fpa[6]); // FPA7, the right lip corner puller
 *
 *   // Live avatars and their stream (WebSocket; binary frames decoded to Float32Array):
 *   await client.avatar("ada").set({ left: "happy", transition_s: 1 });
 *   const stream = client.stream({ avatars: ["ada"], onFrame: (frame) => console.log(frame.avatars.get("ada")[18]) });
 *   stream.close();
 */

export const VERSION = "0.1.0";
export const DEFAULT_BASE_URL = "http://127.0.0.1:8000";

/** @typedef {[number, number, number]} Vad [valence, arousal, dominance], each in [-1, 1] */

/**
 * The paper's face edits: VAD shifts in [-2, 2] and a weight in [-1, 3]; all default to 0 (no edit).
 * @typedef {object} Edits
 * @property {number} [dv]
 * @property {number} [da]
 * @property {number} [dd]
 * @property {number} [weight] the side's VAD is scaled by 1 + weight
 */

/**
 * One side's emotion on the wire: exactly one of `keyword` and `vad`, plus optional edits.
 * @typedef {Edits & {keyword?: string, vad?: Vad}} Emotion
 */

/**
 * What a side can be in a request: a keyword, a VAD (an array or a typed array), or a wire Emotion.
 * @typedef {string | Vad | ArrayLike<number> | Emotion} EmotionLike
 */

/**
 * A retargeting target with options (see docs/retargeting.md); a bare name like "arkit" needs none.
 * @typedef {object} OutputSpec
 * @property {string} target
 * @property {"camel" | "pascal"} [case] arkit: Apple's camelCase or Unreal's PascalCase
 * @property {"1" | "0"} [version] vrm: VRM 1.0 presets or VRM 0.x names
 * @property {boolean} [letters] facs: add FACS A-E intensity letters
 */

/**
 * Region weights in [0, 1] that scale `outputs` (1 = the emotion as is, 0 = off).
 * @typedef {{brows?: number, eyes?: number, mouth?: number, head?: number}} Regions
 */

/**
 * A (3 x 12) linear map VAD -> FPA, one row of 12 coefficients per axis.
 * @typedef {{valence: number[], arousal: number[], dominance: number[]}} Beta
 */

/**
 * The body of POST /v1/face; field names are the wire's. An absent `right` copies `left`, edits included.
 * @typedef {object} FaceRequest
 * @property {EmotionLike} left the character's own left side
 * @property {EmotionLike} [right]
 * @property {Edits} [both] edits applied to both sides
 * @property {number} [inter_face] I+/- in [-1, 1]: 1 puts both sides at their mean
 * @property {number} [bias] left-bias b of Eq. 4, in [-1, 1]
 * @property {number} [bias_valence_weight] c of Eq. 4, in [0, 1] (the service's default: 0.25)
 * @property {"left" | "mean" | "right"} [symmetric_source] the side driving the seven symmetric FPAs
 * @property {Beta} [beta] a custom map, e.g. a `fit(...)` result's beta
 * @property {(string | OutputSpec)[]} [outputs] rig targets: fpa, arkit, facs, vrm, head, mpeg4
 * @property {Regions} [regions] region weights applied to `outputs`
 * @property {boolean} [speaking] lower the mouth region of `outputs` for visemes
 */

/**
 * The query of GET /v1/face: no edits, beta or regions (use `face` for those).
 * @typedef {object} FaceQuery
 * @property {string | Vad | ArrayLike<number>} left a keyword or a VAD
 * @property {string | Vad | ArrayLike<number>} [right]
 * @property {number} [inter_face]
 * @property {number} [bias]
 * @property {number} [bias_valence_weight]
 * @property {"left" | "mean" | "right"} [symmetric_source]
 * @property {string[]} [outputs]
 * @property {boolean} [speaking]
 */

/**
 * @typedef {object} SvgOptions
 * @property {boolean} [mirror] draw the character's left on the viewer's left
 * @property {number} [size] width in pixels, 16..4096 (the service's default: 256; height is 1.2x)
 * @property {AbortSignal} [signal]
 */

/** @typedef {{signal?: AbortSignal}} CallOptions */
/** @typedef {{vad: Vad, fpa: number[]}} Side one side: VAD after edits and clamping, FPA1..FPA12 */
/** @typedef {{left: Side, right: Side, outputs?: Record<string, any>}} Face */
/** @typedef {{keyword: string, vad: Vad, source: string}} Keyword */
/** @typedef {{name: string, action_units: string[]}} Pole */
/**
 * @typedef {object} Part
 * @property {number} id 1..12
 * @property {string} name
 * @property {[number, number]} range
 * @property {boolean} asymmetric
 * @property {{positive: Pole, negative: Pole | null}} poles
 */
/** @typedef {{parts: Part[], beta: Beta, bias_valence_weight: number}} Model */
/** @typedef {{name?: string, vad: Vad, fpa: number[]}} Sample */
/** @typedef {{beta: Beta, residual_rms: number[]}} FitResult */
/** @typedef {{status: string}} Health */
/**
 * A flow document (section 4.1): keyframe or clip tracks per side, optional bias and inter-face tracks.
 * See the `flow` of the stream's `play` message; field names are the wire's.
 * @typedef {{left: object, right?: object, bias?: object[], inter_face?: object[], loop?: boolean}} Flow
 */
/**
 * The body of POST /v1/flows/render.
 * @typedef {object} FlowRenderRequest
 * @property {Flow} flow
 * @property {number} [fps] 1..1000 (the service's default: 60)
 * @property {number} [start] the first frame's time, seconds (0)
 * @property {number} [end] the last frame's time, inclusive (the flow's duration)
 * @property {number} [bias_valence_weight] c of Eq. 4, in [0, 1]
 * @property {"left" | "mean" | "right"} [symmetric_source]
 */
/** @typedef {{vad: Vad[], fpa: number[][]}} RenderedSide one side over T frames: (T, 3) and (T, 12) */
/**
 * @typedef {object} FlowRender frame k is at `start + k / fps`
 * @property {number} fps
 * @property {number} start
 * @property {number} count the number of frames T
 * @property {number} duration the flow's duration, seconds
 * @property {number[]} t
 * @property {RenderedSide} left
 * @property {RenderedSide} right
 */

/**
 * The body of PUT /v1/avatars/{id}: a face request's emotion fields, plus how to get there.
 * @typedef {object} AvatarTarget
 * @property {EmotionLike} left
 * @property {EmotionLike} [right] defaults to `left`
 * @property {Edits} [both]
 * @property {number} [inter_face]
 * @property {number} [bias]
 * @property {number} [bias_valence_weight]
 * @property {"left" | "mean" | "right"} [symmetric_source] cross-faded over the transition when changed
 * @property {number} [transition_s] seconds from the face shown now to this one (0.5)
 * @property {"linear" | "smooth" | "cubic" | "step"} [ease] ("smooth")
 * @property {{brows?: number, eyes?: number, mouth?: number, head?: number}} [regions] layering weights kept
 *   with the avatar (scale its rig outputs); `{}` resets them, leaving it out keeps them
 * @property {boolean} [speaking] lower the mouth region of its outputs so visemes can be layered
 */
/**
 * Options of `avatar(id).play(flow, options)`; `loop` overrides the flow's own.
 * @typedef {object} PlayOptions
 * @property {boolean} [loop]
 * @property {number} [transition_s] fade in from the current face over this many seconds (0.5)
 * @property {"linear" | "smooth" | "cubic" | "step"} [ease]
 * @property {number} [bias_valence_weight]
 * @property {"left" | "mean" | "right"} [symmetric_source]
 * @property {AbortSignal} [signal]
 */
/**
 * A live avatar's face at `t` (Unix seconds); `until` is when it rests (null: a looping flow).
 * @typedef {{id: string, t: number, left: Side, right: Side, moving: boolean, until: number | null, rev: number, expires: number}} AvatarFace
 */
/**
 * A page of live avatars in id order; pass `next` as `after` for the next page (null: the last).
 * @typedef {{avatars: {id: string, moving: boolean, rev: number, expires: number}[], next: string | null, count: number}} AvatarList
 */
/**
 * A handle on one live avatar; nothing is sent until a method is called.
 * @typedef {object} AvatarHandle
 * @property {string} id
 * @property {(target: AvatarTarget, options?: CallOptions) => Promise<AvatarFace>} set PUT /v1/avatars/{id}
 * @property {(flow: Flow, options?: PlayOptions) => Promise<AvatarFace>} play PUT /v1/avatars/{id}/flow
 * @property {(options?: {at?: number, outputs?: string[], signal?: AbortSignal}) => Promise<AvatarFace>} get GET /v1/avatars/{id}; `outputs` adds rig targets
 * @property {(options?: CallOptions) => Promise<void>} delete DELETE /v1/avatars/{id}; a 404 after a retried 503
 *   or a lost answer resolves (the avatar is gone, perhaps by that attempt)
 */
/**
 * A client's live avatars: called, a page of them in id order starting with `prefix`, after `after` (GET
 * /v1/avatars, limit 1..1000, 100 by default); `putMany` moves every avatar of `targets` (id -> target) as
 * `avatar(id).set` moves one, in ONE write (PUT /v1/avatars): all are checked before any is written (a bad one
 * rejects naming its id), past the service's avatar limit none is (409), and streams see one change. Resolves
 * to each avatar's `rev` (one for the write) and `until`, by id, with their `count`.
 * @typedef {((options?: {prefix?: string, after?: string, limit?: number, signal?: AbortSignal}) => Promise<AvatarList>) & {putMany: (targets: Record<string, AvatarTarget>, options?: CallOptions) => Promise<{avatars: Record<string, {rev: number, until: number | null}>, count: number}>}} AvatarsHandle
 */
/**
 * A baked flow as float32 frames (POST /v1/flows/render with Accept: application/octet-stream).
 * @typedef {object} FlowFrames
 * @property {number} fps
 * @property {number} start
 * @property {number} count the number of frames T
 * @property {Float32Array} fpa T * 24 floats: per frame left FPA1..FPA12, then right FPA1..FPA12
 */
/**
 * One frame of a stream: the faces of (some of) the subscribed avatars at `t` (Unix seconds).
 * @typedef {object} StreamFrame
 * @property {number} seq the connection's frame number from 0 (it starts again after a reconnect)
 * @property {number} t
 * @property {number} skipped ticks dropped since the previous frame
 * @property {boolean} changesOnly `avatars` holds only the avatars that moved since the previous frame
 * @property {string[]} ids the avatars of this frame, in order
 * @property {Float32Array | Float64Array} fpa ids.length * 24 floats (float32 from binary frames)
 * @property {Map<string, Float32Array | Float64Array>} avatars id -> its 24 floats, left FPA1..12 then
 *   right FPA1..12 (a view into `fpa`)
 */
/**
 * Options of `client.stream(options)`.
 * @typedef {object} StreamOptions
 * @property {string[]} [avatars] ids to subscribe to, in order
 * @property {number} [fps] 1..120 (60)
 * @property {"binary" | "json"} [encoding] ("binary")
 * @property {boolean} [changesOnly] frames list only the avatars that moved (false)
 * @property {boolean} [push] a write to a subscribed avatar arrives at once, in a frame between two
 *   ticks (true); false keeps frames on the tick grid
 * @property {(frame: StreamFrame) => void} [onFrame]
 * @property {(error: AsymfaceError) => void} [onError] the service's `error` messages (the stream goes
 *   on), and why the stream ended when it ends on an error
 * @property {() => void} [onOpen] each connection's `ready`
 * @property {typeof WebSocket} [WebSocket] a constructor where there is no global one (Node 20)
 * @property {boolean} [reconnect] reconnect and subscribe again after a drop or a restart (true)
 * @property {number} [retries] attempts before giving up; the count starts again once connected (10)
 * @property {number} [backoffMs] first wait, doubled each attempt, times 0.5..1 (100)
 * @property {number} [maxDelayMs] longest wait between attempts (2000)
 */

/**
 * The one error of the client. `status`, `code`, `detail` and `suggestions` are the service's error body;
 * without an HTTP answer `status` is null and `code` is "timeout" or "network_error".
 */
export class AsymfaceError extends Error {
  /**
   * @param {string} detail
   * @param {{status?: number | null, code?: string, suggestions?: string[], cause?: unknown}} [fields]
   */
  constructor(detail, { status = null, code = "asymface_error", suggestions = [], cause } = {}) {
    super(detail, cause === undefined ? undefined : { cause });
    this.name = "AsymfaceError";
    /** @type {number | null} */
    this.status = status;
    /** @type {string} */
    this.code = code;
    /** @type {string} */
    this.detail = detail;
    /** @type {string[]} */
    this.suggestions = suggestions;
  }
}

/** @param {unknown} value */
function isVector(value) {
  return Array.isArray(value) || ArrayBuffer.isView(value);
}

/**
 * @param {EmotionLike} value
 * @returns {Emotion}
 */
function emotion(value) {
  if (typeof value === "string") return { keyword: value };
  if (isVector(value)) return { vad: /** @type {Vad} */ (Array.from(/** @type {ArrayLike<number>} */ (value))) };
  const side = { .../** @type {Emotion} */ (value) };
  // JSON.stringify writes a typed array as an object {"0": ...}: send a plain array.
  if (side.vad && ArrayBuffer.isView(side.vad)) side.vad = /** @type {Vad} */ (Array.from(side.vad));
  return side;
}

/** @param {unknown} value */
function sideQuery(value) {
  if (typeof value === "string") return value;
  if (isVector(value)) return Array.from(/** @type {ArrayLike<number>} */ (value)).join(",");
  const side = /** @type {Emotion} */ (value);
  return side.keyword ?? (side.vad ?? []).join(",");
}

/**
 * @param {FaceRequest} req
 * @returns {object}
 */
function faceBody(req) {
  const body = { ...req, left: emotion(req.left) };
  if (req.right !== undefined && req.right !== null) body.right = emotion(req.right);
  return body;
}

/**
 * @param {Record<string, unknown>} params
 * @returns {URLSearchParams}
 */
function query(params) {
  const q = new URLSearchParams();
  for (const [key, value] of Object.entries(params)) {
    if (value === undefined || value === null) continue;
    if (key === "left" || key === "right") q.set(key, sideQuery(value));
    else if (Array.isArray(value)) {
      if (value.length) q.set(key, value.join(","));
    } else q.set(key, String(value));
  }
  return q;
}

/** @param {{mirror?: boolean, size?: number}} options */
function svgParams({ mirror, size } = {}) {
  return { mirror: mirror ? true : undefined, size };
}

/**
 * @param {number} ms
 * @param {AbortSignal} [signal] cuts the wait short, rejecting with its reason
 */
function sleep(ms, signal) {
  return new Promise((resolve, reject) => {
    if (signal?.aborted) return reject(signal.reason);
    const done = () => {
      signal?.removeEventListener("abort", abort);
      resolve(undefined);
    };
    const timer = setTimeout(done, ms);
    const abort = () => {
      clearTimeout(timer);
      reject(signal?.reason);
    };
    signal?.addEventListener("abort", abort, { once: true });
  });
}

/** Marks an abort of our own timer, to tell it from the caller's signal. */
const TIMEOUT = Symbol("timeout");

/**
 * A client of the asymface HTTP API v1. Every method returns a Promise and rejects with AsymfaceError
 * (or with the caller's abort reason when its `signal` aborts).
 */
export class AsymfaceClient {
  #baseUrl;
  #timeoutMs;
  #retries;
  #backoffMs;
  #maxDelayMs;
  #totalMs;
  #headers;
  #fetch;
  #apiKey;

  /**
   * @param {object} [options]
   * @param {string} [options.baseUrl] the service; "" means the page's own origin in a browser
   * @param {number} [options.timeoutMs] bound of each attempt, answer and body included (5000)
   * @param {number} [options.retries] retries after a 503 or a network failure (2); 0 never retries
   * @param {number} [options.backoffMs] wait before the first retry, doubled each time, times 0.5..1 (250)
   * @param {number} [options.maxDelayMs] longest wait between attempts, also for Retry-After (4000)
   * @param {number} [options.totalMs] no retry starts later than this after the first attempt (10000)
   * @param {Record<string, string>} [options.headers] sent with every request
   * @param {typeof fetch} [options.fetch] a fetch to use instead of the global one (tests, proxies)
   * @param {string} [options.apiKey] sent as `Authorization: Bearer` and in a stream's hello
   */
  constructor({
    baseUrl = DEFAULT_BASE_URL,
    apiKey,
    timeoutMs = 5000,
    retries = 2,
    backoffMs = 250,
    maxDelayMs = 4000,
    totalMs = 10_000,
    headers = {},
    fetch: fetchImpl,
  } = {}) {
    this.#baseUrl = baseUrl.replace(/\/+$/, "");
    this.#timeoutMs = timeoutMs;
    this.#retries = retries;
    this.#backoffMs = backoffMs;
    this.#maxDelayMs = maxDelayMs;
    this.#totalMs = totalMs;
    this.#apiKey = apiKey;
    this.#headers = apiKey === undefined ? headers : { authorization: `Bearer ${apiKey}`, ...headers };
    // Called unbound, the global fetch throws "Illegal invocation" in browsers.
    this.#fetch = fetchImpl ?? ((input, init) => globalThis.fetch(input, init));
  }

  /** @returns {string} */
  get baseUrl() {
    return this.#baseUrl;
  }

  /**
   * @param {string} path
   * @param {Record<string, unknown>} [params]
   */
  #url(path, params) {
    const q = params ? query(params).toString() : "";
    return `${this.#baseUrl}${path}${q ? `?${q}` : ""}`;
  }

  /**
   * @param {number} attempt
   * @param {Response | null} response
   */
  #delay(attempt, response) {
    const after = response?.headers.get("retry-after")?.trim();
    if (after && /^\d+$/.test(after)) return Math.min(this.#maxDelayMs, Number(after) * 1000);
    return Math.min(this.#maxDelayMs, this.#backoffMs * 2 ** attempt) * (0.5 + Math.random() / 2);
  }

  /**
   * Send one call, retrying 503s and network failures, at most `retries` times within `totalMs`.
   *
   * A 503 means "unknown": a write (PUT or DELETE /v1/avatars/...) may have been applied before the
   * service lost its store's answer; so may a call whose answer was lost. Every v1 call is idempotent
   * (PUT and DELETE end in the same state however often they land; the POSTs store nothing), so every
   * call is retried; a non-idempotent call, were one added, must not be retried after a 503.
   * @template T
   * @param {string} method
   * @param {string} url
   * @param {{body?: unknown, signal?: AbortSignal, read: (response: Response) => Promise<T>, answers?: number[], answersAfterUnknown?: number[], accept?: string}} call
   *   `answers`: statuses besides 2xx that `read` reads as an answer, never retried;
   *   `answersAfterUnknown`: statuses that are an answer once an earlier attempt may have been applied
   *   (DELETE's 404: gone, perhaps by that attempt)
   * @returns {Promise<T>}
   */
  async #send(method, url, { body, signal, read, answers = [], answersAfterUnknown = [], accept = "application/json, image/svg+xml" }) {
    /** @type {Record<string, string>} */
    const headers = { accept, ...this.#headers };
    if (body !== undefined) headers["content-type"] = "application/json";
    const started = Date.now();
    let unknown = false; // an earlier attempt may have been applied: a 503, or a request sent and its answer lost
    for (let attempt = 0; ; attempt++) {
      signal?.throwIfAborted();
      const controller = new AbortController();
      const timer = setTimeout(() => controller.abort(TIMEOUT), this.#timeoutMs);
      const forward = () => controller.abort(signal?.reason);
      signal?.addEventListener("abort", forward, { once: true });
      /** @type {AsymfaceError} */
      let error;
      /** @type {Response | null} */
      let response = null;
      try {
        response = await this.#fetch(url, {
          method,
          headers,
          body: body === undefined ? undefined : JSON.stringify(body),
          signal: controller.signal,
        });
        if (response.ok || answers.includes(response.status) || (unknown && answersAfterUnknown.includes(response.status))) {
          return await read(response);
        }
        error = await errorOf(response);
        if (response.status !== 503) throw error;
        unknown = true;
      } catch (exc) {
        if (signal?.aborted) throw signal.reason;
        if (exc instanceof AsymfaceError) throw exc;
        // A refused connection sent nothing; any other failure may have reached the service.
        unknown ||= /** @type {any} */ (exc)?.cause?.code !== "ECONNREFUSED";
        error = controller.signal.reason === TIMEOUT
          ? new AsymfaceError(`no answer to ${method} ${url} within ${this.#timeoutMs} ms`, { code: "timeout", cause: exc })
          : new AsymfaceError(`${method} ${url} failed: ${describe(exc)}`, { code: "network_error", cause: exc });
      } finally {
        clearTimeout(timer);
        signal?.removeEventListener("abort", forward);
      }
      const wait = this.#delay(attempt, response);
      if (attempt >= this.#retries || Date.now() - started + wait > this.#totalMs) {
        throw attempt > 0 && error.status === null
          ? new AsymfaceError(`${error.detail} (after ${attempt + 1} attempts)`, { code: error.code, cause: error.cause })
          : error;
      }
      await sleep(wait, signal);
    }
  }

  /**
   * @param {string} method
   * @param {string} path
   * @param {{params?: Record<string, unknown>, body?: unknown, signal?: AbortSignal}} [call]
   * @returns {Promise<any>}
   */
  #json(method, path, { params, body, signal } = {}) {
    return this.#send(method, this.#url(path, params), { body, signal, read: readJson });
  }

  /**
   * @param {string} method
   * @param {string} path
   * @param {{params?: Record<string, unknown>, body?: unknown, signal?: AbortSignal}} call
   * @returns {Promise<string>}
   */
  #svg(method, path, { params, body, signal }) {
    return this.#send(method, this.#url(path, params), { body, signal, read: readSvg });
  }

  /**
   * POST /v1/face: the face of one emotion per side. A side is a keyword, a VAD or a wire Emotion.
   * @param {FaceRequest} req
   * @param {CallOptions} [options]
   * @returns {Promise<Face>}
   */
  face(req, { signal } = {}) {
    return this.#json("POST", "/v1/face", { body: faceBody(req), signal });
  }

  /**
   * POST /v1/faces: many faces in one request, each the face `face(req)` gives for that element, in order.
   * The service takes 1 to ASYMFACE_MAX_BATCH_FACES (10,000 by default); a bad element rejects with the error
   * `face` would give, its detail naming the element (`faces[3].left.vad[0]: ...`).
   * @param {Iterable<FaceRequest>} reqs
   * @param {CallOptions} [options]
   * @returns {Promise<Face[]>}
   */
  async faces(reqs, { signal } = {}) {
    const doc = await this.#json("POST", "/v1/faces", { body: { faces: Array.from(reqs, (req) => faceBody(req)) }, signal });
    return doc.faces;
  }

  /**
   * GET /v1/face: the same face from a query string (cacheable; no edits, beta or regions).
   * @param {FaceQuery} params
   * @param {CallOptions} [options]
   * @returns {Promise<Face>}
   */
  faceQuery(params, { signal } = {}) {
    return this.#json("GET", "/v1/face", { params: { ...params }, signal });
  }

  /**
   * POST /v1/face.svg: the face of `face(req)` drawn as an SVG document.
   * @param {FaceRequest} req
   * @param {SvgOptions} [options]
   * @returns {Promise<string>}
   */
  faceSvg(req, { mirror, size, signal } = {}) {
    return this.#svg("POST", "/v1/face.svg", { params: svgParams({ mirror, size }), body: faceBody(req), signal });
  }

  /**
   * GET /v1/face.svg: the face of `faceQuery(params)` drawn as SVG.
   * @param {FaceQuery} params
   * @param {SvgOptions} [options]
   * @returns {Promise<string>}
   */
  faceSvgQuery(params, { mirror, size, signal } = {}) {
    return this.#svg("GET", "/v1/face.svg", { params: { ...params, ...svgParams({ mirror, size }) }, signal });
  }

  /**
   * POST /v1/fpa.svg: draw a face given as FPAs (e.g. a stream frame's `left` and `right`).
   * @param {number[]} left 12 FPA intensities
   * @param {number[]} [right] defaults to `left`
   * @param {SvgOptions} [options]
   * @returns {Promise<string>}
   */
  fpaSvg(left, right, { mirror, size, signal } = {}) {
    const body = { left: Array.from(left), right: right ? Array.from(right) : undefined };
    return this.#svg("POST", "/v1/fpa.svg", { params: svgParams({ mirror, size }), body, signal });
  }

  /**
   * POST /v1/flows/render: a flow's faces baked at `fps` from `start` to `end` (one frame: start = end).
   * @param {FlowRenderRequest} req
   * @param {CallOptions} [options]
   * @returns {Promise<FlowRender>}
   */
  renderFlow(req, { signal } = {}) {
    return this.#json("POST", "/v1/flows/render", { body: req, signal });
  }

  /**
   * A raw WebSocket to /v1/stream (ws: or wss: from the base URL); the caller speaks the stream protocol.
   * @param {{WebSocket?: typeof WebSocket}} [options] a constructor where there is no global one (Node 20)
   * @returns {WebSocket}
   */
  streamSocket({ WebSocket: Socket = globalThis.WebSocket } = {}) {
    return new Socket(this.#streamUrl());
  }

  /** ws: or wss: of /v1/stream; baseUrl "" is the page's own origin. */
  #streamUrl() {
    const base = this.#baseUrl || globalThis.location?.origin || "";
    return `${base.replace(/^http/, "ws")}/v1/stream`;
  }

  /**
   * WebSocket /v1/stream: frames of `avatars` at `fps`, to `onFrame`; it reconnects with backoff after a
   * dropped connection or a service restart and subscribes again. `close()` ends it.
   * @param {StreamOptions} [options]
   * @returns {AsymfaceStream}
   */
  stream(options = {}) {
    return new AsymfaceStream(this.#streamUrl(), { key: this.#apiKey, ...options });
  }

  /**
   * A handle on the live avatar `id` ([A-Za-z0-9_.-]{1,64}): set, play, get and delete.
   * @param {string} id
   * @returns {AvatarHandle}
   */
  avatar(id) {
    const path = `/v1/avatars/${encodeURIComponent(id)}`;
    return {
      id,
      set: (target, { signal } = {}) => this.#json("PUT", path, { body: faceBody(target), signal }),
      play: (flow, { signal, ...options } = {}) => this.#json("PUT", `${path}/flow`, { body: { flow, ...options }, signal }),
      get: ({ at, outputs, signal } = {}) => this.#json("GET", path, { params: { at, outputs }, signal }),
      // Idempotent in its end state: a retry that finds the avatar gone (404) after an attempt that may
      // have deleted it resolves, as the first attempt would have.
      delete: ({ signal } = {}) =>
        this.#send("DELETE", this.#url(path), { signal, read: async () => undefined, answersAfterUnknown: [404] }),
    };
  }

  /**
   * Every live avatar: `avatars({prefix, after, limit})` is a page of them (GET /v1/avatars), and
   * `avatars.putMany({id: target, ...})` writes many in ONE PUT /v1/avatars; see AvatarsHandle.
   * @type {AvatarsHandle}
   */
  get avatars() {
    /** @param {{prefix?: string, after?: string, limit?: number, signal?: AbortSignal}} [options] */
    const page = ({ prefix, after, limit, signal } = {}) =>
      this.#json("GET", "/v1/avatars", { params: { prefix: prefix || undefined, after: after || undefined, limit }, signal });
    /**
     * @param {Record<string, AvatarTarget>} targets
     * @param {CallOptions} [options]
     */
    const putMany = (targets, { signal } = {}) => {
      // Each target as avatar(id).set sends it; idempotent as a PUT is, so retried after a 503 (all or none landed).
      const avatars = Object.fromEntries(Object.entries(targets).map(([id, target]) => [id, faceBody(target)]));
      return this.#json("PUT", "/v1/avatars", { body: { avatars }, signal });
    };
    return Object.assign(page, { putMany });
  }

  /**
   * POST /v1/flows/render as float32 frames: T * 24 floats, 96 bytes a frame, for engines.
   * @param {FlowRenderRequest} req
   * @param {CallOptions} [options]
   * @returns {Promise<FlowFrames>}
   */
  renderFlowFrames(req, { signal } = {}) {
    return this.#send("POST", this.#url("/v1/flows/render"), { body: req, signal, accept: "application/octet-stream", read: readFrames });
  }

  /**
   * The URL of GET /v1/face.svg, for an `<img src>`; fetches nothing.
   * @param {FaceQuery} params
   * @param {{mirror?: boolean, size?: number}} [options]
   * @returns {string}
   */
  faceSvgUrl(params, { mirror, size } = {}) {
    return this.#url("/v1/face.svg", { ...params, ...svgParams({ mirror, size }) });
  }

  /**
   * GET /v1/keywords: keywords starting with `prefix`, alphabetical (at most `limit`, the service's default 50).
   * @param {{prefix?: string, limit?: number, signal?: AbortSignal}} [options]
   * @returns {Promise<Keyword[]>}
   */
  async keywords({ prefix, limit, signal } = {}) {
    return (await this.#json("GET", "/v1/keywords", { params: { prefix: prefix || undefined, limit }, signal })).keywords;
  }

  /**
   * GET /v1/keywords/{word}; an unknown word rejects with code "unknown_keyword" and `suggestions`.
   * @param {string} word
   * @param {CallOptions} [options]
   * @returns {Promise<Keyword>}
   */
  keyword(word, { signal } = {}) {
    return this.#json("GET", `/v1/keywords/${encodeURIComponent(word)}`, { signal });
  }

  /**
   * GET /v1/model: the 12 FPAs, the beta in use and Eq. 4's default c.
   * @param {CallOptions} [options]
   * @returns {Promise<Model>}
   */
  model({ signal } = {}) {
    return this.#json("GET", "/v1/model", { signal });
  }

  /**
   * GET /v1/model/samples: Table 1's 18 emotions with VAD and FPA intensities.
   * @param {CallOptions} [options]
   * @returns {Promise<Sample[]>}
   */
  async samples({ signal } = {}) {
    return (await this.#json("GET", "/v1/model/samples", { signal })).samples;
  }

  /**
   * POST /v1/model/fit: a beta fitted to `samples` (at least 3) by Eq. 2, "per-axis" or "joint".
   * @param {Sample[]} samples
   * @param {"per-axis" | "joint"} [method]
   * @param {CallOptions} [options]
   * @returns {Promise<FitResult>}
   */
  fit(samples, method = "per-axis", { signal } = {}) {
    return this.#json("POST", "/v1/model/fit", { body: { samples, method }, signal });
  }

  /**
   * GET /healthz: liveness, `{status: "ok", version}`.
   * @param {CallOptions} [options]
   * @returns {Promise<Health>}
   */
  health({ signal } = {}) {
    return this.#json("GET", "/healthz", { signal });
  }

  /**
   * GET /readyz: readiness; `status` is "ready", "degraded" or "starting" (a 503, not retried).
   * @param {CallOptions} [options]
   * @returns {Promise<Health>}
   */
  ready({ signal } = {}) {
    // A 503 with a status ("starting") is readiness's answer "not yet", not a failure to retry.
    return this.#send("GET", this.#url("/readyz"), { signal, read: readReadiness, answers: [503] });
  }
}

/** @param {unknown} exc */
function describe(exc) {
  const cause = /** @type {{cause?: {code?: string, message?: string}}} */ (exc)?.cause;
  const text = exc instanceof Error ? exc.message : String(exc);
  // Node's fetch says only "fetch failed"; the reason (ECONNREFUSED...) is in its cause.
  return cause?.code ? `${text} (${cause.code})` : text;
}

/**
 * @param {Response} response
 * @returns {Promise<any>}
 */
async function readJson(response) {
  const text = await response.text();
  try {
    return JSON.parse(text);
  } catch (exc) {
    throw new AsymfaceError(`cannot read the answer of ${response.url || "the service"}: not JSON`, {
      status: response.status,
      code: "unexpected_response",
      cause: exc,
    });
  }
}

/**
 * @param {Response} response
 * @returns {Promise<string>}
 */
async function readSvg(response) {
  const type = response.headers.get("content-type") ?? "";
  const text = await response.text();
  if (!type.includes("svg")) {
    throw new AsymfaceError(`expected image/svg+xml from ${response.url || "the service"}, got ${type || "no type"}`, {
      status: response.status,
      code: "unexpected_response",
    });
  }
  return text;
}

/**
 * @param {Response} response
 * @returns {Promise<Health>}
 */
async function readReadiness(response) {
  const text = await response.text();
  const body = parse(text);
  if (typeof body?.status === "string" && body.error === undefined) return body;
  if (!response.ok) throw errorFrom(response, text, body);
  throw new AsymfaceError(`cannot read the answer of ${response.url || "the service"}: no status`, {
    status: response.status,
    code: "unexpected_response",
  });
}

/**
 * @param {string} text
 * @returns {any} the JSON value, or null when `text` is not JSON
 */
function parse(text) {
  try {
    return JSON.parse(text);
  } catch {
    return null; // not the service's body: a proxy page or another server
  }
}

/**
 * The error an unsuccessful answer stands for: the service's body when it has one, else the status.
 * @param {Response} response
 * @returns {Promise<AsymfaceError>}
 */
async function errorOf(response) {
  const text = await response.text();
  return errorFrom(response, text, parse(text));
}

/**
 * @param {Response} response
 * @param {string} text
 * @param {any} body
 */
function errorFrom(response, text, body) {
  if (body && typeof body.error === "string" && typeof body.detail === "string") {
    return new AsymfaceError(body.detail, {
      status: response.status,
      code: body.error,
      suggestions: Array.isArray(body.suggestions) ? body.suggestions : [],
    });
  }
  const snippet = text.trim().replace(/\s+/g, " ").slice(0, 200);
  return new AsymfaceError(`HTTP ${response.status} ${response.statusText}${snippet ? `: ${snippet}` : ""}`, {
    status: response.status,
    code: `http_${response.status}`,
  });
}

/**
 * @param {Response} response
 * @returns {Promise<FlowFrames>}
 */
async function readFrames(response) {
  const type = response.headers.get("content-type") ?? "";
  const bytes = await response.arrayBuffer();
  if (!type.includes("octet-stream") || bytes.byteLength % 96 !== 0) {
    throw new AsymfaceError(`expected float32 frames from ${response.url || "the service"}, got ${type || "no type"}`, {
      status: response.status,
      code: "unexpected_response",
    });
  }
  const view = new DataView(bytes);
  const fpa = new Float32Array(bytes.byteLength / 4);
  for (let i = 0; i < fpa.length; i++) fpa[i] = view.getFloat32(4 * i, true);
  return {
    fps: Number(response.headers.get("x-asymface-fps")),
    start: Number(response.headers.get("x-asymface-start")),
    count: bytes.byteLength / 96,
    fpa,
  };
}

// --- the stream -------------------------------------------------------------------------------------

/** The binary frame of protocol version 1 (docs/streaming.md): a 24-byte header, records of 100 bytes. */
export const FRAME_HEADER_BYTES = 24;
export const FRAME_RECORD_BYTES = 100;
export const FLOATS_PER_AVATAR = 24;
const FLAG_CHANGES_ONLY = 0x01;
const AVATAR_ID = /^[A-Za-z0-9_.-]{1,64}$/;
/** Ids per subscribe message: far below the service's 1 MiB message limit. */
const SUBSCRIBE_CHUNK = 5000;
/** Close codes that the same connection would meet again: end the stream with an error. */
const PERMANENT_CLOSE_CODES = new Set([1002, 1003, 1007, 1008, 1009, 1010]);

/** @param {string} detail */
function unreadable(detail) {
  return new AsymfaceError(detail, { code: "unexpected_message" });
}

/**
 * Decode a binary stream frame with a DataView (little-endian whatever the platform's byte order).
 *
 *   offset 0 magic "AF", 2 u8 version 1, 3 u8 flags (bit 0 changes_only), 4 u32 seq, 8 f64 t,
 *   16 u32 count, 20 u16 floats per avatar (24), 22 u16 skipped; then `count` records of a u32 index
 *   into the last `subscribed` list and 24 f32 (left FPA1..FPA12, right FPA1..FPA12).
 * @param {ArrayBuffer | ArrayBufferView} data
 * @param {string[]} ids the last `subscribed` list
 * @returns {StreamFrame}
 */
export function decodeFrame(data, ids) {
  const view = ArrayBuffer.isView(data) ? new DataView(data.buffer, data.byteOffset, data.byteLength) : new DataView(data);
  if (view.byteLength < FRAME_HEADER_BYTES) throw unreadable(`a frame has a 24-byte header, got ${view.byteLength} bytes`);
  const version = view.getUint8(2);
  const per = view.getUint16(20, true);
  if (view.getUint8(0) !== 0x41 || view.getUint8(1) !== 0x46 || version !== 1 || per !== FLOATS_PER_AVATAR) {
    throw unreadable(`not a version 1 frame: version ${version}, ${per} floats`);
  }
  const count = view.getUint32(16, true);
  if (view.byteLength !== FRAME_HEADER_BYTES + count * FRAME_RECORD_BYTES) {
    throw unreadable(`${count} records need ${FRAME_HEADER_BYTES + count * FRAME_RECORD_BYTES} bytes, got ${view.byteLength}`);
  }
  const fpa = new Float32Array(count * FLOATS_PER_AVATAR);
  const names = new Array(count);
  /** @type {Map<string, Float32Array>} */
  const avatars = new Map();
  for (let i = 0; i < count; i++) {
    const offset = FRAME_HEADER_BYTES + i * FRAME_RECORD_BYTES;
    const index = view.getUint32(offset, true);
    if (index >= ids.length) throw unreadable(`a record names avatar index ${index}, the subscription has ${ids.length}`);
    for (let k = 0; k < FLOATS_PER_AVATAR; k++) fpa[i * FLOATS_PER_AVATAR + k] = view.getFloat32(offset + 4 + 4 * k, true);
    names[i] = ids[index];
    avatars.set(ids[index], fpa.subarray(i * FLOATS_PER_AVATAR, (i + 1) * FLOATS_PER_AVATAR));
  }
  return {
    seq: view.getUint32(4, true),
    t: view.getFloat64(8, true),
    skipped: view.getUint16(22, true),
    changesOnly: (view.getUint8(3) & FLAG_CHANGES_ONLY) !== 0,
    ids: names,
    fpa,
    avatars,
  };
}

/**
 * A JSON stream frame `{type: "frame", seq, t, skipped, avatars: {id: {left, right}}}` as a StreamFrame
 * (float64; JSON frames carry no changes_only flag, the stream knows it).
 * @param {any} doc
 * @param {boolean} [changesOnly]
 * @returns {StreamFrame}
 */
export function decodeJsonFrame(doc, changesOnly = false) {
  const names = Object.keys(doc.avatars);
  const fpa = new Float64Array(names.length * FLOATS_PER_AVATAR);
  /** @type {Map<string, Float64Array>} */
  const avatars = new Map();
  names.forEach((id, i) => {
    const face = doc.avatars[id];
    fpa.set(face.left, i * FLOATS_PER_AVATAR);
    fpa.set(face.right, i * FLOATS_PER_AVATAR + 12);
    avatars.set(id, fpa.subarray(i * FLOATS_PER_AVATAR, (i + 1) * FLOATS_PER_AVATAR));
  });
  return { seq: doc.seq, t: doc.t, skipped: doc.skipped ?? 0, changesOnly, ids: names, fpa, avatars };
}

/** @param {string[]} ids */
function checkIds(ids) {
  if (!Array.isArray(ids)) throw new TypeError("avatars must be an array of ids");
  ids.forEach((id, i) => {
    if (typeof id !== "string" || !AVATAR_ID.test(id) || id === "self") {
      throw new AsymfaceError(`avatars[${i}] must match [A-Za-z0-9_.-]{1,64} and not be 'self', got ${JSON.stringify(id)}`, {
        code: "invalid_message",
      });
    }
  });
  return ids;
}

/**
 * A stream of frames from WebSocket /v1/stream that reconnects and subscribes again by itself; made by
 * `client.stream(options)`. Frames go to `onFrame`; `close()` ends it; `finished` resolves when it has
 * ended, with null (closed, or the service ended an idle stream) or the AsymfaceError that ended it
 * (attempts spent: "network_error"; a close the service would repeat, such as a wrong key (1008):
 * "stream_closed", with `closeCode`).
 */
export class AsymfaceStream {
  #url;
  #Socket;
  #options;
  /** @type {Map<string, true>} the subscription asked for, in order */
  #wanted = new Map();
  /** @type {Set<string>} what the current connection has asked the service for */
  #requested = new Set();
  /** @type {string[]} the service's last `subscribed` list */
  #table = [];
  #helloSent = false;
  #fresh = true;
  /** @type {WebSocket | null} */
  #socket = null;
  #closed = false;
  #attempt = 0;
  #connections = 0;
  /** @type {ReturnType<typeof setTimeout> | undefined} */
  #timer;
  /** @type {(error: AsymfaceError | null) => void} */
  #finish = () => {};
  /** @type {Promise<AsymfaceError | null>} */
  finished;

  /**
   * @param {string} url ws: or wss: URL of /v1/stream
   * @param {StreamOptions & {key?: string}} options
   */
  constructor(url, options) {
    const { avatars = [], fps = 60, encoding = "binary", WebSocket: Socket = globalThis.WebSocket } = options;
    if (!Number.isInteger(fps) || fps < 1 || fps > 120) throw new RangeError(`fps must be an integer within [1, 120], got ${fps}`);
    if (encoding !== "binary" && encoding !== "json") throw new RangeError(`encoding must be "binary" or "json", got ${encoding}`);
    if (typeof Socket !== "function") {
      throw new TypeError("no WebSocket: pass options.WebSocket (Node 20: run with --experimental-websocket)");
    }
    this.#url = url;
    this.#Socket = Socket;
    this.#options = { reconnect: true, retries: 10, backoffMs: 100, maxDelayMs: 2000, changesOnly: false, ...options, fps, encoding };
    for (const id of checkIds(avatars)) this.#wanted.set(id, true);
    this.finished = new Promise((resolve) => (this.#finish = resolve));
    this.#connect();
  }

  /** @returns {string[]} the service's subscription on this connection, in the order of binary records */
  get avatars() {
    return [...this.#table];
  }

  /** @returns {string[]} the subscription asked for; every new connection subscribes to it again */
  get wanted() {
    return [...this.#wanted.keys()];
  }

  /** @returns {number} connections opened so far (1 + the reconnects) */
  get connections() {
    return this.#connections;
  }

  /** @returns {boolean} */
  get closed() {
    return this.#closed;
  }

  /** @param {string[]} ids added to the subscription, in order */
  subscribe(ids) {
    for (const id of checkIds(ids)) this.#wanted.set(id, true);
    this.#flush();
  }

  /** @param {string[]} [ids] removed from the subscription; none: all */
  unsubscribe(ids) {
    if (ids === undefined) this.#wanted.clear();
    else for (const id of checkIds(ids)) this.#wanted.delete(id);
    this.#flush();
  }

  /** End the stream: no more frames, no reconnect. */
  close() {
    if (this.#closed) return;
    this.#closed = true;
    clearTimeout(this.#timer);
    const socket = this.#socket;
    this.#socket = null;
    socket?.close(1000);
    this.#finish(null);
  }

  #connect() {
    if (this.#closed) return;
    this.#requested = new Set();
    this.#table = [];
    this.#helloSent = false;
    this.#fresh = true;
    /** @type {WebSocket} */
    let socket;
    try {
      socket = new this.#Socket(this.#url);
    } catch (exc) {
      this.#end(new AsymfaceError(`cannot open the stream ${this.#url}: ${describe(exc)}`, { code: "network_error", cause: exc }));
      return;
    }
    socket.binaryType = "arraybuffer";
    this.#socket = socket;
    socket.addEventListener("open", () => {
      if (socket !== this.#socket) return;
      this.#connections += 1;
      this.#flush();
    });
    socket.addEventListener("message", (event) => {
      if (socket === this.#socket) this.#receive(event.data);
    });
    socket.addEventListener("close", (event) => {
      if (socket !== this.#socket) return; // closed by close(), or replaced already
      this.#socket = null;
      this.#lost(event.code, event.reason);
    });
    // An error comes before the close, with nothing more to tell (1006). Node 20's WebSocket fires no
    // close at all after a failed connection, so the error is taken as the close; the close is ignored.
    socket.addEventListener("error", () => {
      if (socket !== this.#socket) return;
      this.#socket = null;
      try {
        socket.close();
      } catch {
        // closing a socket that never opened may throw in some implementations
      }
      this.#lost(1006, "");
    });
  }

  /** Send what brings this connection to the wanted subscription: hello first. */
  #flush() {
    const socket = this.#socket;
    if (!socket || socket.readyState !== 1) return; // the next connection sends it all on open
    if (!this.#helloSent) {
      const { fps, encoding, changesOnly, push, key } = this.#options;
      const hello = { type: "hello", fps, encoding, changes_only: changesOnly || undefined, push: push === false ? false : undefined, key };
      socket.send(JSON.stringify(hello));
      this.#helloSent = true;
    }
    const drop = [...this.#requested].filter((id) => !this.#wanted.has(id));
    if (drop.length) socket.send(JSON.stringify({ type: "unsubscribe", avatars: drop }));
    for (const id of drop) this.#requested.delete(id);
    const add = [...this.#wanted.keys()].filter((id) => !this.#requested.has(id));
    for (let i = 0; i < add.length; i += SUBSCRIBE_CHUNK) {
      socket.send(JSON.stringify({ type: "subscribe", avatars: add.slice(i, i + SUBSCRIBE_CHUNK) }));
    }
    for (const id of add) this.#requested.add(id);
  }

  /** @param {unknown} data */
  #receive(data) {
    const { onFrame, onError, onOpen, changesOnly } = this.#options;
    if (typeof data !== "string") {
      /** @type {StreamFrame} */
      let frame;
      try {
        frame = decodeFrame(/** @type {ArrayBuffer} */ (data), this.#table);
      } catch (error) {
        onError?.(/** @type {AsymfaceError} */ (error));
        return;
      }
      onFrame?.(frame);
      return;
    }
    const msg = parse(data);
    if (msg?.type === "frame") {
      const frame = decodeJsonFrame(msg, Boolean(changesOnly) && !this.#fresh);
      this.#fresh = false;
      onFrame?.(frame);
    } else if (msg?.type === "subscribed") {
      this.#table = msg.avatars;
      this.#fresh = true;
    } else if (msg?.type === "ready") {
      this.#attempt = 0; // a working connection: a later drop gets the full count of attempts again
      this.#fresh = true;
      onOpen?.();
    } else if (msg?.type === "error") {
      onError?.(new AsymfaceError(msg.detail, { code: msg.error, suggestions: msg.suggestions ?? [] }));
    }
  }

  /**
   * @param {number} code
   * @param {string} reason
   */
  #lost(code, reason) {
    if (this.#closed) return;
    const detail = `the stream ${this.#url} closed with code ${code}${reason ? `: ${reason}` : ""}`;
    if (code === 1000) {
      this.#closed = true;
      this.#finish(null);
      return;
    }
    const error = Object.assign(new AsymfaceError(detail, { code: "stream_closed" }), { closeCode: code });
    if (PERMANENT_CLOSE_CODES.has(code) || !this.#options.reconnect) {
      this.#end(error);
      return;
    }
    const { retries, backoffMs, maxDelayMs } = this.#options;
    if (this.#attempt >= retries) {
      // 1006 is all a WebSocket tells of a refused connection: the service is not there.
      const cause = code === 1006 ? "the connection failed" : detail;
      this.#end(Object.assign(new AsymfaceError(`cannot reach the stream ${this.#url}: ${cause} (after ${this.#attempt + 1} attempts)`, {
        code: code === 1006 ? "network_error" : "stream_closed",
      }), { closeCode: code }));
      return;
    }
    const delay = Math.min(maxDelayMs, backoffMs * 2 ** this.#attempt) * (0.5 + Math.random() / 2);
    this.#attempt += 1;
    this.#timer = setTimeout(() => this.#connect(), delay);
  }

  /** @param {AsymfaceError} error */
  #end(error) {
    this.#closed = true;
    this.#options.onError?.(error);
    this.#finish(error);
  }
}
