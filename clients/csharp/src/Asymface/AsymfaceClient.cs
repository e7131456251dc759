// AsymfaceClient: the HTTP API v1 over System.Net.Http.HttpClient, with the Python client's arguments,
// defaults, retry rule and error mapping. What each endpoint sends is built in Requests.cs; streams are
// AsymfaceStream's. Nothing here parses JSON by hand: Newtonsoft reads every answer into Models.cs.
using System;
using System.Collections.Generic;
using System.Diagnostics;
using System.Globalization;
using System.IO;
using System.Linq;
using System.Net;
using System.Net.Http;
using System.Net.Sockets;
using System.Reflection;
using System.Text;
using System.Threading;
using System.Threading.Tasks;
using Newtonsoft.Json;
using Newtonsoft.Json.Linq;

namespace Asymface
{
    /// <summary>A client of the asymface HTTP API v1. Thread-safe; keep one for many calls (it reuses connections).
    /// </summary>
    /// <remarks>
    /// `apiKey` is sent as Authorization: Bearer KEY (and in a stream's hello) to a service with ASYMFACE_API_KEYS.
    /// `timeout` bounds each attempt (default 5 s); `retry` says how often and for how long a 503 or a lost
    /// connection is retried (by default twice, honouring Retry-After, within 10 s; <c>new Retry(count: 0)</c>: never).
    /// A 503 on a write means "unknown, retry": see Retry. `handler` goes to HttpClient (tests, proxies).
    /// </remarks>
    public sealed class AsymfaceClient : IDisposable
    {
        public const string DefaultBaseUrl = "http://127.0.0.1:8000";
        public static readonly TimeSpan DefaultTimeout = TimeSpan.FromSeconds(5);
        public static readonly string Version = "0.1.0";
        static readonly string UserAgent = "asymface-client/" + Version + " (csharp; " + Environment.Version + ")";

        readonly HttpClient http;
        readonly string baseUrl;

        public AsymfaceClient(
            string baseUrl = DefaultBaseUrl,
            string apiKey = null,
            TimeSpan? timeout = null,
            Retry retry = null,
            IDictionary<string, string> headers = null,
            HttpMessageHandler handler = null)
        {
            if (baseUrl == null) throw new ArgumentNullException("baseUrl");
            this.baseUrl = baseUrl.TrimEnd('/');
            ApiKey = apiKey;
            Timeout = timeout ?? DefaultTimeout;
            Retry = retry ?? Retry.Default;
            http = handler == null ? new HttpClient() : new HttpClient(handler);
            http.Timeout = System.Threading.Timeout.InfiniteTimeSpan; // each attempt has its own timeout
            http.DefaultRequestHeaders.TryAddWithoutValidation("User-Agent", UserAgent);
            http.DefaultRequestHeaders.TryAddWithoutValidation("Accept", "application/json, image/svg+xml");
            if (apiKey != null) http.DefaultRequestHeaders.TryAddWithoutValidation("Authorization", "Bearer " + apiKey);
            if (headers != null)
            {
                foreach (var h in headers)
                {
                    http.DefaultRequestHeaders.Remove(h.Key);
                    http.DefaultRequestHeaders.TryAddWithoutValidation(h.Key, h.Value);
                }
            }
        }

        public string BaseUrl { get { return baseUrl; } }

        public string ApiKey { get; private set; }

        public TimeSpan Timeout { get; private set; }

        public Retry Retry { get; private set; }

        public void Dispose()
        {
            http.Dispose();
        }

        public override string ToString()
        {
            return "<AsymfaceClient " + baseUrl + ">";
        }

        // --- faces ---------------------------------------------------------------------------------

        /// <summary>POST /v1/face: the face of one emotion per side.</summary>
        /// <remarks>`left` and `right` are each a keyword ("sad") or a VAD (new[] {0.8, 0.37, 0.41}). An absent
        /// `right` copies `left`, edits included. `interFace` is I± in [-1, 1], `bias` the left-bias b of Eq. 4,
        /// `biasValenceWeight` Eq. 4's c (null: the service's 0.25), `symmetricSource` the side driving the seven
        /// symmetric FPAs, `beta` a custom map. `outputs` are rig targets ("arkit", new Output("facs", letters: true)),
        /// scaled by `regions` and, with `speaking`, with the mouth lowered for visemes.</remarks>
        public Task<Face> FaceAsync(
            Emotion left,
            Emotion right = null,
            Edits leftEdits = null,
            Edits rightEdits = null,
            Edits bothEdits = null,
            double interFace = 0.0,
            double bias = 0.0,
            double? biasValenceWeight = null,
            string symmetricSource = SymmetricSource.Left,
            Beta beta = null,
            IEnumerable<Output> outputs = null,
            Regions regions = null,
            bool speaking = false,
            CancellationToken cancellationToken = default(CancellationToken))
        {
            var request = new FaceRequest(left, right, leftEdits, rightEdits, bothEdits, interFace, bias,
                biasValenceWeight, symmetricSource, beta, outputs, regions, speaking);
            return SendJsonAsync<Face>(new Call("POST", "/v1/face", request.ToJson()), cancellationToken);
        }

        /// <summary>POST /v1/faces: many faces in one request, each the Face that FaceAsync gives for it.</summary>
        /// <remarks>The service takes 1 to ASYMFACE_MAX_BATCH_FACES (10,000) faces; a bad element raises the error
        /// FaceAsync would, its detail naming the element (faces[3].left.vad[0]: ...).</remarks>
        public async Task<IList<Face>> FacesAsync(IEnumerable<FaceRequest> faces, CancellationToken cancellationToken = default(CancellationToken))
        {
            var list = new JArray(faces.Select(f => f.ToJson()));
            var call = new Call("POST", "/v1/faces", new JObject { { "faces", list } }) { Field = "faces" };
            return await SendJsonAsync<List<Face>>(call, cancellationToken).ConfigureAwait(false);
        }

        /// <summary>GET /v1/face: the same face as FaceAsync, from a query string (cacheable; no edits, beta or regions).</summary>
        public Task<Face> FaceQueryAsync(
            Emotion left,
            Emotion right = null,
            double interFace = 0.0,
            double bias = 0.0,
            double? biasValenceWeight = null,
            string symmetricSource = SymmetricSource.Left,
            IEnumerable<string> outputs = null,
            bool speaking = false,
            CancellationToken cancellationToken = default(CancellationToken))
        {
            var q = new Query().Add("left", left.ToQuery());
            if (right != null) q.Add("right", right.ToQuery());
            if (interFace != 0.0) q.Add("inter_face", interFace);
            if (bias != 0.0) q.Add("bias", bias);
            if (biasValenceWeight.HasValue) q.Add("bias_valence_weight", biasValenceWeight.Value);
            if (symmetricSource != SymmetricSource.Left) q.Add("symmetric_source", symmetricSource);
            q.AddNames("outputs", outputs);
            if (speaking) q.Add("speaking", "true");
            return SendJsonAsync<Face>(new Call("GET", "/v1/face" + q, null), cancellationToken);
        }

        /// <summary>POST /v1/face.svg: the face of `request` drawn as an SVG document.</summary>
        /// <remarks>`mirror` draws the character's left on the viewer's left; `size` is the width in pixels
        /// (16..4096, null: the service's 256).</remarks>
        public async Task<string> FaceSvgAsync(FaceRequest request, bool mirror = false, int? size = null, CancellationToken cancellationToken = default(CancellationToken))
        {
            var q = new Query();
            if (mirror) q.Add("mirror", "true");
            if (size.HasValue) q.Add("size", size.Value);
            var call = new Call("POST", "/v1/face.svg" + q, request.ToJson()) { Expect = "image/svg+xml" };
            return (await SendAsync(call, cancellationToken).ConfigureAwait(false)).Text;
        }

        // --- lexicon and model ---------------------------------------------------------------------

        /// <summary>GET /v1/keywords: keywords of the lexicon starting with `prefix`, alphabetical (limit null: the service's).</summary>
        public async Task<IList<Keyword>> KeywordsAsync(string prefix = "", int? limit = null, CancellationToken cancellationToken = default(CancellationToken))
        {
            var q = new Query();
            if (!string.IsNullOrEmpty(prefix)) q.Add("prefix", prefix);
            if (limit.HasValue) q.Add("limit", limit.Value);
            var call = new Call("GET", "/v1/keywords" + q, null) { Field = "keywords" };
            return await SendJsonAsync<List<Keyword>>(call, cancellationToken).ConfigureAwait(false);
        }

        /// <summary>GET /v1/keywords/{word}: one keyword's VAD and source; an unknown word raises UnknownKeywordException
        /// with Suggestions.</summary>
        public Task<Keyword> KeywordAsync(string word, CancellationToken cancellationToken = default(CancellationToken))
        {
            return SendJsonAsync<Keyword>(new Call("GET", "/v1/keywords/" + Uri.EscapeDataString(word), null), cancellationToken);
        }

        /// <summary>GET /v1/model: the 12 FPAs, beta, bias_valence_weight.</summary>
        public Task<Model> ModelAsync(CancellationToken cancellationToken = default(CancellationToken))
        {
            return SendJsonAsync<Model>(new Call("GET", "/v1/model", null), cancellationToken);
        }

        /// <summary>GET /v1/model/samples: Table 1's 18 emotions with VAD and FPA intensities.</summary>
        public async Task<IList<Sample>> SamplesAsync(CancellationToken cancellationToken = default(CancellationToken))
        {
            var call = new Call("GET", "/v1/model/samples", null) { Field = "samples" };
            return await SendJsonAsync<List<Sample>>(call, cancellationToken).ConfigureAwait(false);
        }

        /// <summary>POST /v1/model/fit: beta fitted to `samples`, method "per-axis" (the default) or "joint".</summary>
        public Task<FitResult> FitAsync(IEnumerable<Sample> samples, string method = "per-axis", CancellationToken cancellationToken = default(CancellationToken))
        {
            var body = new JObject { { "samples", JArray.FromObject(samples) }, { "method", method } };
            return SendJsonAsync<FitResult>(new Call("POST", "/v1/model/fit", body), cancellationToken);
        }

        /// <summary>GET /healthz.</summary>
        public Task<Health> HealthAsync(CancellationToken cancellationToken = default(CancellationToken))
        {
            return SendJsonAsync<Health>(new Call("GET", "/healthz", null), cancellationToken);
        }

        /// <summary>GET /readyz; its 503 ("starting") is an answer, not an error.</summary>
        public Task<Health> ReadyAsync(CancellationToken cancellationToken = default(CancellationToken))
        {
            return SendJsonAsync<Health>(new Call("GET", "/readyz", null) { Answers = new[] { 503 } }, cancellationToken);
        }

        // --- avatars, flows, streams ---------------------------------------------------------------

        /// <summary>A handle on the live avatar `avatarId` ([A-Za-z0-9_.-]{1,64}); sends nothing by itself.</summary>
        public Avatar Avatar(string avatarId)
        {
            return new Avatar(this, avatarId);
        }

        /// <summary>Every live avatar: ListAsync for a page of them, PutManyAsync to write many at once.</summary>
        public Avatars Avatars { get { return new Avatars(this); } }

        /// <summary>POST /v1/flows/render: `flow` (the wire's flow document: a JObject, a JSON string or any object
        /// Newtonsoft serializes) baked at `fps` from `start` to `end` (defaults: 0 and the flow's duration).</summary>
        public Task<FlowRender> RenderFlowAsync(
            object flow,
            int fps = 60,
            double? start = null,
            double? end = null,
            double? biasValenceWeight = null,
            string symmetricSource = SymmetricSource.Left,
            CancellationToken cancellationToken = default(CancellationToken))
        {
            var body = RenderBody(flow, fps, start, end, biasValenceWeight, symmetricSource);
            return SendJsonAsync<FlowRender>(new Call("POST", "/v1/flows/render", body), cancellationToken);
        }

        /// <summary>POST /v1/flows/render with Accept: application/octet-stream: the frames as float32
        /// (Count frames of left FPA1..12, right FPA1..12), 96 bytes a frame on the wire.</summary>
        public async Task<FlowFrames> RenderFlowBinaryAsync(
            object flow,
            int fps = 60,
            double? start = null,
            double? end = null,
            double? biasValenceWeight = null,
            string symmetricSource = SymmetricSource.Left,
            CancellationToken cancellationToken = default(CancellationToken))
        {
            var body = RenderBody(flow, fps, start, end, biasValenceWeight, symmetricSource);
            const string Binary = "application/octet-stream";
            var answer = await SendAsync(new Call("POST", "/v1/flows/render", body) { Accept = Binary, Expect = Binary }, cancellationToken).ConfigureAwait(false);
            int count;
            string frames;
            if (!answer.Headers.TryGetValue("x-asymface-frames", out frames) || !int.TryParse(frames, NumberStyles.None, CultureInfo.InvariantCulture, out count)
                || answer.Bytes.Length != count * BinaryFrame.FloatsPerAvatar * 4)
                throw Unexpected(answer, "a binary render of " + answer.Bytes.Length + " bytes does not hold X-Asymface-Frames: " + frames + " frames of 96 bytes");
            var values = new float[count * BinaryFrame.FloatsPerAvatar];
            BinaryFrame.CopyFloats(answer.Bytes, 0, values, 0, values.Length);
            string fpsText, startText;
            answer.Headers.TryGetValue("x-asymface-fps", out fpsText);
            answer.Headers.TryGetValue("x-asymface-start", out startText);
            return new FlowFrames(
                count,
                fpsText == null ? fps : int.Parse(fpsText, CultureInfo.InvariantCulture),
                startText == null ? (start ?? 0.0) : double.Parse(startText, CultureInfo.InvariantCulture),
                values);
        }

        /// <summary>WebSocket /v1/stream of `avatars`, with this client's URL and key; see AsymfaceStream.</summary>
        public AsymfaceStream Stream(IEnumerable<string> avatars = null, StreamOptions options = null)
        {
            options = (options ?? new StreamOptions()).Clone();
            if (options.Key == null) options.Key = ApiKey;
            if (options.OpenTimeout == null) options.OpenTimeout = Timeout;
            return new AsymfaceStream(baseUrl, avatars, options);
        }

        static JObject RenderBody(object flow, int fps, double? start, double? end, double? biasValenceWeight, string symmetricSource)
        {
            var body = new JObject { { "flow", Wire.Flow(flow) }, { "fps", fps } };
            if (start.HasValue) body["start"] = start.Value;
            if (end.HasValue) body["end"] = end.Value;
            Wire.Mapping(body, biasValenceWeight, symmetricSource);
            return body;
        }

        // --- the one send loop ---------------------------------------------------------------------

        /// <summary>One endpoint's request: what to send, which statuses are answers, whether a retry is safe.</summary>
        internal sealed class Call
        {
            public Call(string method, string pathAndQuery, JToken body)
            {
                Method = method;
                PathAndQuery = pathAndQuery;
                Body = body;
                Idempotent = true;
                Answers = new int[0];
                AnswersAfterUnknown = new int[0];
            }

            public string Method;
            public string PathAndQuery;
            public JToken Body;

            /// <summary>Retried after errors that may have reached the service; every call of API v1 is.</summary>
            public bool Idempotent;

            /// <summary>Statuses besides 2xx that are an answer to decode, not an error (readyz's 503).</summary>
            public int[] Answers;

            /// <summary>Statuses that are an answer once an earlier attempt may have run the call: DELETE's 404
            /// then means "gone", perhaps by that earlier attempt.</summary>
            public int[] AnswersAfterUnknown;

            /// <summary>Replaces the client's Accept header.</summary>
            public string Accept;

            /// <summary>The media type a successful answer must have (image/svg+xml, application/octet-stream); null:
            /// any. Matched by its subtype's name (svg, octet-stream) within the answer's Content-Type, which may carry
            /// parameters (; charset=utf-8).</summary>
            public string Expect;

            /// <summary>The field of the answer's JSON object that holds the result ("faces", "keywords"); null: the
            /// whole document.</summary>
            public string Field;

            public bool IsAnswer(int status, bool unknown)
            {
                return (status >= 200 && status < 300) || Answers.Contains(status) || (unknown && AnswersAfterUnknown.Contains(status));
            }
        }

        /// <summary>An answer read whole: its status, content type, headers (lower-case names) and body.</summary>
        internal sealed class Answer
        {
            public int Status;
            public string Reason;
            public string ContentType;
            public Dictionary<string, string> Headers;
            public byte[] Bytes;
            public string What;

            public string Text { get { return Encoding.UTF8.GetString(Bytes); } }
        }

        /// <summary>SendAsync, then the answer's JSON (or its call's Field of it) read as a T; 204: default(T).</summary>
        internal async Task<T> SendJsonAsync<T>(Call call, CancellationToken cancellationToken)
        {
            var answer = await SendAsync(call, cancellationToken).ConfigureAwait(false);
            if (answer.Status == 204) return default(T);
            JToken doc;
            try
            {
                doc = JToken.Parse(answer.Text);
            }
            catch (JsonException exc)
            {
                throw Unexpected(answer, exc.Message, exc);
            }
            if (call.Field != null)
            {
                var fields = doc as JObject;
                doc = fields == null ? null : fields[call.Field];
            }
            return Read<T>(doc, answer.What);
        }

        static T Read<T>(JToken doc, string what)
        {
            try
            {
                if (doc == null) throw new JsonSerializationException("a field of the answer is missing");
                return doc.ToObject<T>();
            }
            catch (Exception exc)
            {
                if (exc is JsonException || exc is FormatException || exc is InvalidCastException || exc is ArgumentException)
                    throw new UnexpectedResponseException(null, "unexpected_response", "cannot read the answer to " + what + ": " + exc.Message, exc);
                throw;
            }
        }

        static UnexpectedResponseException Unexpected(Answer answer, string why, Exception inner = null)
        {
            return new UnexpectedResponseException(answer.Status, "unexpected_response", "cannot read the answer to " + answer.What + ": " + why, inner);
        }

        /// <summary>The one send loop: `call` sent (and retried as Retry says) until an answer it takes, of the
        /// media type it expects; every other outcome raised as the client's error.</summary>
        internal async Task<Answer> SendAsync(Call call, CancellationToken cancellationToken)
        {
            // Serialized once, by Newtonsoft, for every attempt; NaN goes as the JSON token NaN, so the service's 422
            // names the field that holds it (as the Python client's json.dumps does).
            byte[] content = call.Body == null ? null : Encoding.UTF8.GetBytes(call.Body.ToString(Formatting.None));
            string what = call.Method + " " + baseUrl + call.PathAndQuery;
            int attempt = 0;
            var started = Stopwatch.StartNew();
            bool unknown = false; // an earlier attempt may have been applied (a 503, or sent and then lost)
            while (true)
            {
                double? wait;
                Exception failure = null;
                bool timedOut = false;
                using (var request = new HttpRequestMessage(new HttpMethod(call.Method), baseUrl + call.PathAndQuery))
                using (var attemptToken = CancellationTokenSource.CreateLinkedTokenSource(cancellationToken))
                {
                    if (content != null)
                    {
                        request.Content = new ByteArrayContent(content);
                        request.Content.Headers.TryAddWithoutValidation("Content-Type", "application/json");
                    }
                    if (call.Accept != null)
                    {
                        request.Headers.Remove("Accept");
                        request.Headers.TryAddWithoutValidation("Accept", call.Accept);
                    }
                    attemptToken.CancelAfter(Timeout);
                    Answer answer = null;
                    try
                    {
                        using (var response = await http.SendAsync(request, HttpCompletionOption.ResponseContentRead, attemptToken.Token).ConfigureAwait(false))
                        {
                            answer = await ReadAnswer(response, what).ConfigureAwait(false);
                        }
                    }
                    catch (OperationCanceledException exc)
                    {
                        if (cancellationToken.IsCancellationRequested) throw;
                        failure = exc;
                        timedOut = true;
                    }
                    catch (HttpRequestException exc)
                    {
                        failure = exc;
                    }
                    catch (IOException exc)
                    {
                        failure = exc;
                    }
                    catch (WebException exc)
                    {
                        failure = exc;
                    }
                    if (answer != null)
                    {
                        if (call.IsAnswer(answer.Status, unknown)) return Checked(call, answer);
                        wait = Retry.AfterResponse(attempt, call.Idempotent, answer.Status, RetryAfter(answer), started.Elapsed.TotalSeconds);
                        if (wait == null) throw Errors.FromBody(answer.Status, answer.Reason, answer.Text, what);
                        unknown = true;
                    }
                    else
                    {
                        bool mayHaveRun = timedOut || !NotSent(failure);
                        unknown |= mayHaveRun;
                        wait = Retry.AfterError(attempt, call.Idempotent, mayHaveRun, started.Elapsed.TotalSeconds);
                        if (wait == null) throw TransportError(failure, timedOut, what, attempt + 1);
                    }
                }
                await Task.Delay(TimeSpan.FromSeconds(wait.Value), cancellationToken).ConfigureAwait(false);
                attempt++;
            }
        }

        /// <summary>`answer`, if it has the media type `call` expects; else an UnexpectedResponseException.</summary>
        static Answer Checked(Call call, Answer answer)
        {
            if (call.Expect == null) return answer;
            string subtype = call.Expect.Substring(call.Expect.IndexOf('/') + 1).Split('+')[0];
            if (!answer.ContentType.Contains(subtype))
                throw Unexpected(answer, "expected " + call.Expect + ", got " + answer.ContentType);
            return answer;
        }

        static async Task<Answer> ReadAnswer(HttpResponseMessage response, string what)
        {
            var headers = new Dictionary<string, string>();
            foreach (var h in response.Headers.Concat(response.Content.Headers))
                headers[h.Key.ToLowerInvariant()] = string.Join(",", h.Value.ToArray());
            string type;
            headers.TryGetValue("content-type", out type);
            return new Answer
            {
                Status = (int)response.StatusCode,
                Reason = response.ReasonPhrase,
                ContentType = type ?? "",
                Headers = headers,
                Bytes = await response.Content.ReadAsByteArrayAsync().ConfigureAwait(false),
                What = what,
            };
        }

        static double? RetryAfter(Answer answer)
        {
            string value;
            if (!answer.Headers.TryGetValue("retry-after", out value)) return null;
            value = value.Trim();
            // The HTTP-date form is rare for 503s and would need a clock; the backoff covers it.
            if (value.Length == 0 || !value.All(char.IsDigit)) return null;
            return double.Parse(value, CultureInfo.InvariantCulture);
        }

        /// <summary>Whether `error` was raised before any byte of the request left (a refused connection, DNS):
        /// retrying it cannot run the call twice.</summary>
        static bool NotSent(Exception error)
        {
            for (var e = error; e != null; e = e.InnerException)
            {
                var socket = e as SocketException;
                if (socket != null)
                {
                    var code = socket.SocketErrorCode;
                    return code == SocketError.ConnectionRefused || code == SocketError.HostNotFound
                        || code == SocketError.HostUnreachable || code == SocketError.NetworkUnreachable || code == SocketError.TryAgain;
                }
                var web = e as WebException;
                if (web != null && (web.Status == WebExceptionStatus.ConnectFailure || web.Status == WebExceptionStatus.NameResolutionFailure))
                    return true;
            }
            return false;
        }

        static TransportException TransportError(Exception error, bool timedOut, string what, int attempts)
        {
            string tries = attempts > 1 ? " after " + attempts + " attempts" : "";
            var root = error;
            while (root.InnerException != null) root = root.InnerException;
            string reason = string.IsNullOrEmpty(root.Message) ? root.GetType().Name : root.Message;
            if (timedOut) return new TimedOutException("no answer to " + what + " within the timeout" + tries + ": " + reason, error);
            return new TransportException("transport_error", what + " failed" + tries + ": " + reason, error);
        }
    }
}
