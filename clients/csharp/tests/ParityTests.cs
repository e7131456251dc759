// The C# methods take the Python client's arguments, in its order and with its defaults: each pair of
// signatures is compared, the Python one read by inspect.signature in ASYMFACE_PYTHON.
using System;
using System.Collections.Generic;
using System.Linq;
using System.Reflection;
using System.Text.RegularExpressions;
using System.Threading;
using Newtonsoft.Json.Linq;
using NUnit.Framework;

namespace Asymface.Tests
{
    [TestFixture]
    public class ParityTests
    {
        const string Script = @"
import inspect, json, sys
sys.path.insert(0, sys.argv[1])
from asymface_client import Avatar, Avatars, Client
def sig(f, skip):
    out = []
    for p in inspect.signature(f).parameters.values():
        if p.name in ('self', *skip):
            continue
        if p.default is inspect.Parameter.empty:
            out.append([p.name, '<required>'])
        else:
            out.append([p.name, None if p.default in (None, ()) else p.default])
    return out
print(json.dumps({
    'face': sig(Client.face, ()),
    'face_query': sig(Client.face_query, ()),
    'keywords': sig(Client.keywords, ()),
    'fit': sig(Client.fit, ()),
    'render_flow': sig(Client.render_flow, ('binary',)),
    'set': sig(Avatar.set, ()),
    'play': sig(Avatar.play, ()),
    'get': sig(Avatar.get, ()),
    'avatars': sig(Avatars.__call__, ()),
}))
";

        static JObject python;

        [TestFixtureSetUp]
        public void ReadPython()
        {
            python = JObject.Parse(PythonClient.Run("reading the Python signatures", Script));
        }

        static string Snake(string name)
        {
            return Regex.Replace(name, "([A-Z])", "_$1").ToLowerInvariant();
        }

        static string Show(object value)
        {
            if (value == null) return "null";
            if (value is bool) return (bool)value ? "true" : "false";
            if (value is string) return "'" + value + "'";
            return Convert.ToDouble(value).ToString("R", System.Globalization.CultureInfo.InvariantCulture);
        }

        static string Show(JToken value)
        {
            switch (value.Type)
            {
                case JTokenType.Null: return "null";
                case JTokenType.Boolean: return (bool)value ? "true" : "false";
                case JTokenType.String: return (string)value == "<required>" ? "<required>" : "'" + (string)value + "'";
                default: return ((double)value).ToString("R", System.Globalization.CultureInfo.InvariantCulture);
            }
        }

        static string[] CSharp(MethodInfo method)
        {
            return method.GetParameters()
                .Where(p => p.ParameterType != typeof(CancellationToken))
                .Select(p => Snake(p.Name) + "=" + (p.IsOptional ? Show(p.DefaultValue) : "<required>"))
                .ToArray();
        }

        static string[] Python(string name)
        {
            return ((JArray)python[name]).Select(pair => (string)pair[0] + "=" + Show(pair[1])).ToArray();
        }

        static MethodInfo Method(Type type, string name, Type first = null)
        {
            return type.GetMethods().Single(m => m.Name == name && (first == null || m.GetParameters()[0].ParameterType == first));
        }

        [Test]
        public void MethodsTakeThePythonClientsArgumentsAndDefaults()
        {
            var pairs = new Dictionary<string, MethodInfo>
            {
                { "face", Method(typeof(AsymfaceClient), "FaceAsync") },
                { "face_query", Method(typeof(AsymfaceClient), "FaceQueryAsync") },
                { "keywords", Method(typeof(AsymfaceClient), "KeywordsAsync") },
                { "fit", Method(typeof(AsymfaceClient), "FitAsync") },
                { "render_flow", Method(typeof(AsymfaceClient), "RenderFlowAsync") },
                { "set", Method(typeof(Avatar), "SetAsync", typeof(Emotion)) },
                { "play", Method(typeof(Avatar), "PlayAsync") },
                { "get", Method(typeof(Avatar), "GetAsync") },
                { "avatars", Method(typeof(Avatars), "ListAsync") },
            };
            foreach (var pair in pairs)
                Assert.That(CSharp(pair.Value), Is.EqualTo(Python(pair.Key)), pair.Key + " vs " + pair.Value.Name);
            // FaceRequest and AvatarTarget are face's and set's arguments as values.
            var face = typeof(FaceRequest).GetConstructors().Single();
            Assert.That(face.GetParameters().Select(p => Snake(p.Name) + "=" + (p.IsOptional ? Show(p.DefaultValue) : "<required>")).ToArray(), Is.EqualTo(Python("face")));
            var target = typeof(AvatarTarget).GetConstructors().Single();
            Assert.That(target.GetParameters().Select(p => Snake(p.Name) + "=" + (p.IsOptional ? Show(p.DefaultValue) : "<required>")).ToArray(), Is.EqualTo(Python("set")));
        }

        [Test]
        public void StreamDefaultsAreThePythonClients()
        {
            // Client.stream(avatars, fps=60, encoding="binary", changes_only=False, push=True, reconnect=True, retry=STREAM_RETRY)
            var options = new StreamOptions();
            Assert.That(options.Fps, Is.EqualTo(60));
            Assert.That(options.Encoding, Is.EqualTo("binary"));
            Assert.That(options.ChangesOnly, Is.False);
            Assert.That(options.Push, Is.True);
            Assert.That(options.Reconnect, Is.True);
            Assert.That(options.Retry, Is.SameAs(Retry.Stream));
            Assert.That(AsymfaceClient.DefaultTimeout, Is.EqualTo(TimeSpan.FromSeconds(5)));
            Assert.That(AsymfaceClient.DefaultBaseUrl, Is.EqualTo("http://127.0.0.1:8000"));
        }
    }
}
