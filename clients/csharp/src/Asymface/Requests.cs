// Request bodies: FaceRequest (POST /v1/face, an element of POST /v1/faces) and AvatarTarget (PUT /v1/avatars,
// the stream's `set`), built as Newtonsoft JObjects, and query strings (Query). Values equal to the service's
// defaults are left out, as the Python client leaves them out (clients/python/src/asymface_client/_wire.py); no I/O here.
using System;
using System.Collections.Generic;
using System.Globalization;
using System.Linq;
using Newtonsoft.Json.Linq;

namespace Asymface
{
    /// <summary>One face to compute: the arguments of AsymfaceClient.FaceAsync, with the same defaults.</summary>
    /// <remarks>An absent `right` copies `left`, edits included; with only `rightEdits` the right side is left's
    /// emotion with those edits.</remarks>
    public sealed class FaceRequest
    {
        public FaceRequest(
            Emotion left,
            Emotion right = null,
            Edits leftEdits = null,
            Edits rightEdits = null,
            Edits bothEdits = null,
            double interFace = 0.0,
            double bias = 0.0,
            double? biasValenceWeight = null,
            string symmetricSource = Asymface.SymmetricSource.Left,
            Beta beta = null,
            IEnumerable<Output> outputs = null,
            Regions regions = null,
            bool speaking = false)
        {
            if (left == null) throw new ArgumentNullException("left");
            Left = left;
            Right = right;
            LeftEdits = leftEdits;
            RightEdits = rightEdits;
            BothEdits = bothEdits;
            InterFace = interFace;
            Bias = bias;
            BiasValenceWeight = biasValenceWeight;
            SymmetricSource = symmetricSource ?? Asymface.SymmetricSource.Left;
            Beta = beta;
            Outputs = outputs == null ? new Output[0] : outputs.ToArray();
            Regions = regions;
            Speaking = speaking;
        }

        public Emotion Left { get; private set; }
        public Emotion Right { get; private set; }
        public Edits LeftEdits { get; private set; }
        public Edits RightEdits { get; private set; }
        public Edits BothEdits { get; private set; }
        public double InterFace { get; private set; }
        public double Bias { get; private set; }
        public double? BiasValenceWeight { get; private set; }
        public string SymmetricSource { get; private set; }
        public Beta Beta { get; private set; }
        public IReadOnlyList<Output> Outputs { get; private set; }
        public Regions Regions { get; private set; }
        public bool Speaking { get; private set; }

        /// <summary>The wire's FaceRequest.</summary>
        public JObject ToJson()
        {
            var body = Wire.Sides(Left, Right, LeftEdits, RightEdits, BothEdits, InterFace, Bias, BiasValenceWeight, SymmetricSource);
            if (Beta != null) body["beta"] = JObject.FromObject(Beta);
            if (Outputs.Count > 0) body["outputs"] = Wire.OutputList(Outputs);
            if (Regions != null) body["regions"] = JObject.FromObject(Regions);
            if (Speaking) body["speaking"] = true;
            return body;
        }
    }

    /// <summary>A live avatar's new emotion (the body of PUT /v1/avatars/{id}): the emotion arguments of FaceAsync,
    /// the transition, and the layering. Strings and double[] convert to a target of both sides.</summary>
    /// <remarks>`regions` and `speaking` null keep the avatar's stored layering (the service keeps them).</remarks>
    public sealed class AvatarTarget
    {
        public AvatarTarget(
            Emotion left,
            Emotion right = null,
            Edits leftEdits = null,
            Edits rightEdits = null,
            Edits bothEdits = null,
            double interFace = 0.0,
            double bias = 0.0,
            double? biasValenceWeight = null,
            string symmetricSource = Asymface.SymmetricSource.Left,
            double transitionS = 0.5,
            string ease = Asymface.Ease.Smooth,
            Regions regions = null,
            bool? speaking = null)
        {
            if (left == null) throw new ArgumentNullException("left");
            Left = left;
            Right = right;
            LeftEdits = leftEdits;
            RightEdits = rightEdits;
            BothEdits = bothEdits;
            InterFace = interFace;
            Bias = bias;
            BiasValenceWeight = biasValenceWeight;
            SymmetricSource = symmetricSource ?? Asymface.SymmetricSource.Left;
            TransitionS = transitionS;
            Ease = ease ?? Asymface.Ease.Smooth;
            Regions = regions;
            Speaking = speaking;
        }

        public Emotion Left { get; private set; }
        public Emotion Right { get; private set; }
        public Edits LeftEdits { get; private set; }
        public Edits RightEdits { get; private set; }
        public Edits BothEdits { get; private set; }
        public double InterFace { get; private set; }
        public double Bias { get; private set; }
        public double? BiasValenceWeight { get; private set; }
        public string SymmetricSource { get; private set; }
        public double TransitionS { get; private set; }
        public string Ease { get; private set; }
        public Regions Regions { get; private set; }
        public bool? Speaking { get; private set; }

        public static implicit operator AvatarTarget(string keyword)
        {
            return keyword == null ? null : new AvatarTarget(keyword);
        }

        public static implicit operator AvatarTarget(double[] vad)
        {
            return vad == null ? null : new AvatarTarget(vad);
        }

        /// <summary>The wire's AvatarTarget.</summary>
        public JObject ToJson()
        {
            var body = Wire.Sides(Left, Right, LeftEdits, RightEdits, BothEdits, InterFace, Bias, BiasValenceWeight, SymmetricSource);
            body["transition_s"] = TransitionS;
            body["ease"] = Ease;
            if (Regions != null) body["regions"] = JObject.FromObject(Regions);
            if (Speaking.HasValue) body["speaking"] = Speaking.Value;
            return body;
        }
    }

    /// <summary>The pieces the bodies share.</summary>
    static class Wire
    {
        /// <summary>A wire Emotion: {"keyword": ...} or {"vad": [...]}, plus the edits when given.</summary>
        public static JObject Emotion(Emotion value, Edits edits)
        {
            var side = value.Keyword != null
                ? new JObject { { "keyword", value.Keyword } }
                : new JObject { { "vad", new JArray(value.Vad) } };
            if (edits != null) side.Merge(JObject.FromObject(edits));
            return side;
        }

        public static JObject Sides(
            Emotion left, Emotion right, Edits leftEdits, Edits rightEdits, Edits bothEdits,
            double interFace, double bias, double? biasValenceWeight, string symmetricSource)
        {
            var body = new JObject { { "left", Emotion(left, leftEdits) } };
            if (right != null || rightEdits != null) body["right"] = Emotion(right ?? left, rightEdits);
            if (bothEdits != null) body["both"] = JObject.FromObject(bothEdits);
            if (interFace != 0.0) body["inter_face"] = interFace;
            if (bias != 0.0) body["bias"] = bias;
            Mapping(body, biasValenceWeight, symmetricSource);
            return body;
        }

        /// <summary>Adds the mapping's two options to `body`, each only when it is not the service's default.</summary>
        public static void Mapping(JObject body, double? biasValenceWeight, string symmetricSource)
        {
            if (biasValenceWeight.HasValue) body["bias_valence_weight"] = biasValenceWeight.Value;
            if (symmetricSource != Asymface.SymmetricSource.Left) body["symmetric_source"] = symmetricSource;
        }

        /// <summary>A number as the service reads it back to the same double ("R", invariant culture).</summary>
        public static string Num(double value)
        {
            return value.ToString("R", CultureInfo.InvariantCulture);
        }

        public static JArray OutputList(IEnumerable<Output> outputs)
        {
            var list = new JArray();
            foreach (var o in outputs)
            {
                if (o.IsBare) list.Add(o.Target);
                else list.Add(JObject.FromObject(o));
            }
            return list;
        }

        /// <summary>A flow document given as a JObject, a JSON string, or anything Newtonsoft serializes.</summary>
        public static JToken Flow(object flow)
        {
            if (flow == null) throw new ArgumentNullException("flow");
            var text = flow as string;
            if (text != null) return JToken.Parse(text);
            return flow as JToken ?? JToken.FromObject(flow);
        }
    }

    /// <summary>A query string, built pair by pair ("" with none, else "?k=v&amp;..."); each key and value escaped.</summary>
    sealed class Query
    {
        readonly List<string> pairs = new List<string>();

        public Query Add(string key, string value)
        {
            pairs.Add(Uri.EscapeDataString(key) + "=" + Uri.EscapeDataString(value));
            return this;
        }

        public Query Add(string key, double value)
        {
            return Add(key, Wire.Num(value));
        }

        public Query Add(string key, int value)
        {
            return Add(key, value.ToString(CultureInfo.InvariantCulture));
        }

        /// <summary>Adds `names` comma-separated ("arkit,facs"), unless there are none.</summary>
        public Query AddNames(string key, IEnumerable<string> names)
        {
            var list = names == null ? new string[0] : names.ToArray();
            return list.Length == 0 ? this : Add(key, string.Join(",", list));
        }

        public override string ToString()
        {
            return pairs.Count == 0 ? "" : "?" + string.Join("&", pairs.ToArray());
        }
    }
}
