// The retry rule (Python's _retry.py), the error mapping of answers that are not the service's and the query
// strings sent, driven through a scripted HttpMessageHandler: no sockets, so each answer is exactly the one named.
using System;
using System.Collections.Generic;
using System.Net;
using System.Net.Http;
using System.Text;
using System.Threading;
using System.Threading.Tasks;
using NUnit.Framework;

namespace Asymface.Tests
{
    /// <summary>Answers requests from a script, one answer per request, and records what was asked.</summary>
    sealed class ScriptedHandler : HttpMessageHandler
    {
        readonly Queue<Func<HttpResponseMessage>> answers = new Queue<Func<HttpResponseMessage>>();
        public readonly List<string> Requests = new List<string>();

        public ScriptedHandler Then(int status, string body, string retryAfter = null, string type = "application/json")
        {
            answers.Enqueue(() =>
            {
                var response = new HttpResponseMessage((HttpStatusCode)status) { Content = new StringContent(body, Encoding.UTF8, type) };
                if (retryAfter != null) response.Headers.TryAddWithoutValidation("Retry-After", retryAfter);
                return response;
            });
            return this;
        }

        protected override Task<HttpResponseMessage> SendAsync(HttpRequestMessage request, CancellationToken cancellationToken)
        {
            Requests.Add(request.Method + " " + request.RequestUri.PathAndQuery);
            if (answers.Count == 0) throw new InvalidOperationException("no answer scripted for request " + Requests.Count);
            return Task.FromResult(answers.Dequeue()());
        }
    }

    [TestFixture]
    public class RetryTests
    {
        const string Busy = @"{""error"": ""hub_unavailable"", ""detail"": ""the avatar store is unavailable""}";
        const string Ok = @"{""status"": ""ok""}";

        static AsymfaceClient With(ScriptedHandler handler, Retry retry = null)
        {
            return new AsymfaceClient("http://asymface.test", retry: retry ?? new Retry(backoff: 0.001), handler: handler);
        }

        [Test]
        public async Task A503IsRetriedHonouringRetryAfterUntilItIsAnswered()
        {
            var handler = new ScriptedHandler().Then(503, Busy, "0").Then(503, Busy, "0").Then(200, Ok);
            var health = await With(handler).HealthAsync();
            Assert.That(health.Status, Is.EqualTo("ok"));
            Assert.That(handler.Requests.Count, Is.EqualTo(3));
        }

        [Test]
        public void Three503sRaiseServiceUnavailableWithTheServicesDetail()
        {
            var handler = new ScriptedHandler().Then(503, Busy, "0").Then(503, Busy, "0").Then(503, Busy, "0");
            var error = Assert.Throws<ServiceUnavailableException>(() => With(handler).Avatar("a").SetAsync("happy").GetAwaiter().GetResult());
            Assert.That(error.Status, Is.EqualTo(503));
            Assert.That(error.Code, Is.EqualTo("hub_unavailable"));
            Assert.That(error.Message, Is.EqualTo("the avatar store is unavailable"));
            Assert.That(handler.Requests, Is.EqualTo(new[] { "PUT /v1/avatars/a", "PUT /v1/avatars/a", "PUT /v1/avatars/a" }));
        }

        [Test]
        public void RetryCountZeroNeverRetries()
        {
            var handler = new ScriptedHandler().Then(503, Busy, "0").Then(200, Ok);
            Assert.Throws<ServiceUnavailableException>(() => With(handler, new Retry(count: 0)).HealthAsync().GetAwaiter().GetResult());
            Assert.That(handler.Requests.Count, Is.EqualTo(1));
        }

        [Test]
        public void A4xxIsNeverRetried()
        {
            var handler = new ScriptedHandler().Then(422, @"{""error"": ""invalid_request"", ""detail"": ""bias: bad""}").Then(200, Ok);
            var error = Assert.Throws<InvalidRequestException>(() => With(handler).FaceAsync("happy").GetAwaiter().GetResult());
            Assert.That(error.Status, Is.EqualTo(422));
            Assert.That(handler.Requests.Count, Is.EqualTo(1));
        }

        [Test]
        public async Task ADeletesLate404AfterA503MeansGone()
        {
            var handler = new ScriptedHandler().Then(503, Busy, "0").Then(404, @"{""error"": ""unknown_avatar"", ""detail"": ""no live avatar 'a'""}");
            await With(handler).Avatar("a").DeleteAsync();
            Assert.That(handler.Requests.Count, Is.EqualTo(2));
        }

        [Test]
        public void ADeletesFirst404IsAnError()
        {
            var handler = new ScriptedHandler().Then(404, @"{""error"": ""unknown_avatar"", ""detail"": ""no live avatar 'a'""}");
            var error = Assert.Throws<InvalidRequestException>(() => With(handler).Avatar("a").DeleteAsync().GetAwaiter().GetResult());
            Assert.That(error.Code, Is.EqualTo("unknown_avatar"));
        }

        [Test]
        public void ReadinessStartingIsAnAnswerNotAnError()
        {
            var handler = new ScriptedHandler().Then(503, @"{""status"": ""starting""}");
            Assert.That(With(handler).ReadyAsync().Result.Status, Is.EqualTo("starting"));
            Assert.That(handler.Requests.Count, Is.EqualTo(1));
        }

        [Test]
        public void AForeignBodyIsMappedByStatusAndQuoted()
        {
            var handler = new ScriptedHandler().Then(502, "<html>Bad Gateway</html>", type: "text/html");
            var error = Assert.Throws<ServerErrorException>(() => With(handler).HealthAsync().GetAwaiter().GetResult());
            Assert.That(error.Code, Is.EqualTo("http_502"));
            StringAssert.StartsWith("HTTP 502 Bad Gateway from GET http://asymface.test/healthz: <html>Bad Gateway</html>", error.Detail);
        }

        [Test]
        public void ASuccessThatIsNotTheContractIsUnexpected()
        {
            var handler = new ScriptedHandler().Then(200, @"{""faces"": 3}");
            Assert.Throws<UnexpectedResponseException>(() => With(handler).FaceAsync("happy").GetAwaiter().GetResult());
        }

        [Test]
        public void AnAnswerOfAnotherMediaTypeIsUnexpected()
        {
            var svg = With(new ScriptedHandler().Then(200, Ok));
            var error = Assert.Throws<UnexpectedResponseException>(() => svg.FaceSvgAsync(new FaceRequest("happy")).GetAwaiter().GetResult());
            StringAssert.Contains("POST http://asymface.test/v1/face.svg: expected image/svg+xml, got application/json", error.Detail);
            var binary = With(new ScriptedHandler().Then(200, Ok));
            error = Assert.Throws<UnexpectedResponseException>(() => binary.RenderFlowBinaryAsync("{}").GetAwaiter().GetResult());
            StringAssert.Contains("expected application/octet-stream, got application/json", error.Detail);
            Assert.That(error.Status, Is.EqualTo(200));
            // A parameter on the media type is no reason to refuse the answer.
            var drawn = With(new ScriptedHandler().Then(200, "<svg/>", type: "image/svg+xml"));
            Assert.That(drawn.FaceSvgAsync(new FaceRequest("happy")).Result, Is.EqualTo("<svg/>"));
        }

        [Test]
        public void AnAnswerWithoutItsListIsUnexpected()
        {
            const string Other = @"{""other"": []}";
            var calls = new Dictionary<string, Func<AsymfaceClient, Task>>
            {
                { "POST /v1/faces", c => c.FacesAsync(new[] { new FaceRequest("happy") }) },
                { "GET /v1/keywords", c => c.KeywordsAsync() },
                { "GET /v1/model/samples", c => c.SamplesAsync() },
                { "PUT /v1/avatars", c => c.Avatars.PutManyAsync(new Dictionary<string, AvatarTarget> { { "a", "happy" } }) },
            };
            foreach (var call in calls)
            {
                var client = With(new ScriptedHandler().Then(200, Other));
                var error = Assert.Throws<UnexpectedResponseException>(() => call.Value(client).GetAwaiter().GetResult(), call.Key);
                StringAssert.StartsWith("cannot read the answer to " + call.Key.Split(' ')[0], error.Detail, call.Key);
                StringAssert.Contains(call.Key.Split(' ')[1], error.Detail, call.Key);
            }
        }

        [Test]
        public void QueryStringsLeaveOutTheServicesDefaults()
        {
            const string Missing = @"{""error"": ""unknown_avatar"", ""detail"": ""no such avatar""}";
            var handler = new ScriptedHandler();
            var client = With(handler);
            var calls = new Func<Task>[]
            {
                () => client.FaceQueryAsync("sad"),
                () => client.FaceQueryAsync(new[] { 0.1, -0.2, 0.3 }, "happy", interFace: 0.5, bias: -0.3, biasValenceWeight: 0.25,
                    symmetricSource: SymmetricSource.Right, outputs: new[] { "arkit", "facs" }, speaking: true),
                () => client.FaceSvgAsync(new FaceRequest("happy")),
                () => client.FaceSvgAsync(new FaceRequest("happy"), mirror: true, size: 64),
                () => client.KeywordsAsync(),
                () => client.KeywordsAsync("s", 2),
                () => client.Avatar("a b").GetAsync(),
                () => client.Avatar("a b").GetAsync(at: 1.5, outputs: new[] { "arkit" }),
                () => client.Avatars.ListAsync("p", "p-1", 10),
            };
            foreach (var call in calls)
            {
                handler.Then(404, Missing);
                Assert.Throws<InvalidRequestException>(() => call().GetAwaiter().GetResult());
            }
            Assert.That(handler.Requests, Is.EqualTo(new[]
            {
                "GET /v1/face?left=sad",
                "GET /v1/face?left=0.1%2C-0.2%2C0.3&right=happy&inter_face=0.5&bias=-0.3&bias_valence_weight=0.25&symmetric_source=right&outputs=arkit%2Cfacs&speaking=true",
                "POST /v1/face.svg",
                "POST /v1/face.svg?mirror=true&size=64",
                "GET /v1/keywords",
                "GET /v1/keywords?prefix=s&limit=2",
                "GET /v1/avatars/a%20b",
                "GET /v1/avatars/a%20b?at=1.5&outputs=arkit",
                "GET /v1/avatars?prefix=p&after=p-1&limit=10",
            }));
        }

        [Test]
        public void TheDelaysAreThePythonClients()
        {
            var retry = new Retry();
            Assert.That(retry.Count, Is.EqualTo(2));
            Assert.That(retry.Total, Is.EqualTo(10.0));
            for (int attempt = 0; attempt < 6; attempt++)
            {
                double full = Math.Min(4.0, 0.25 * Math.Pow(2, attempt));
                double d = retry.Delay(attempt);
                Assert.That(d, Is.InRange(0.5 * full, full));
            }
            Assert.That(retry.Delay(0, 100.0), Is.EqualTo(4.0)); // Retry-After, capped by max_delay
            Assert.That(retry.Delay(0, 1.0), Is.EqualTo(1.0));
            Assert.That(retry.AfterResponse(0, true, 503, 1.0, 9.5), Is.Null); // would start past total
            Assert.That(retry.AfterResponse(2, true, 503, 0.0, 0.0), Is.Null); // attempts spent
            Assert.That(retry.AfterResponse(0, false, 503, 0.0, 0.0), Is.Null); // not idempotent
            Assert.That(retry.AfterResponse(0, true, 500, 0.0, 0.0), Is.Null); // not a retried status
            Assert.That(retry.AfterError(0, false, false, 0.0), Is.Not.Null); // never sent: safe to retry
            Assert.That(retry.AfterError(0, false, true, 0.0), Is.Null);
            Assert.That(Retry.Stream.Count, Is.EqualTo(10));
            Assert.That(Retry.Stream.MaxDelay, Is.EqualTo(2.0));
        }
    }
}
