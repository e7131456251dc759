// The client's typed values: what a call sends (Emotion, Edits, Regions, Output, Beta, Sample, AvatarTarget)
// and what it returns (Face, AvatarFace, ...), named as the wire's JSON. No I/O and no parsing by hand:
// answers are read by Newtonsoft.Json into these classes. A VAD is [valence, arousal, dominance], each in
// [-1, 1]; an FPA vector is 12 numbers, FPA1..FPA12. "Left" is the character's own left (FACS, ARKit).
using System;
using System.Collections.Generic;
using System.Linq;
using Newtonsoft.Json;
using Newtonsoft.Json.Linq;

namespace Asymface
{
    /// <summary>The values `symmetric_source` takes: the side that drives the seven symmetric FPAs.</summary>
    public static class SymmetricSource
    {
        public const string Left = "left";
        public const string Mean = "mean";
        public const string Right = "right";
    }

    /// <summary>The eases of transitions and flows.</summary>
    public static class Ease
    {
        public const string Linear = "linear";
        public const string Smooth = "smooth";
        public const string Cubic = "cubic";
        public const string Step = "step";
    }

    /// <summary>What a face side can be: a keyword ("sad") or a VAD triple. Strings and double[] convert to it.</summary>
    public sealed class Emotion
    {
        Emotion(string keyword, double[] vad)
        {
            Keyword = keyword;
            Vad = vad;
        }

        /// <summary>The keyword, or null for a VAD.</summary>
        public string Keyword { get; private set; }

        /// <summary>The VAD triple, or null for a keyword.</summary>
        public double[] Vad { get; private set; }

        public static Emotion FromKeyword(string keyword)
        {
            if (keyword == null) throw new ArgumentNullException("keyword");
            return new Emotion(keyword, null);
        }

        public static Emotion FromVad(double valence, double arousal, double dominance)
        {
            return new Emotion(null, new[] { valence, arousal, dominance });
        }

        public static Emotion FromVad(IEnumerable<double> vad)
        {
            if (vad == null) throw new ArgumentNullException("vad");
            return new Emotion(null, vad.ToArray());
        }

        public static implicit operator Emotion(string keyword)
        {
            return keyword == null ? null : FromKeyword(keyword);
        }

        public static implicit operator Emotion(double[] vad)
        {
            return vad == null ? null : FromVad(vad);
        }

        /// <summary>The side as GET /v1/face reads it: the keyword, or "v,a,d" (round-trip decimals).</summary>
        public string ToQuery()
        {
            if (Keyword != null) return Keyword;
            return string.Join(",", Vad.Select(Wire.Num).ToArray());
        }

        public override string ToString()
        {
            return Keyword ?? "[" + ToQuery() + "]";
        }
    }

    /// <summary>The paper's face edits of one side (or both): VAD shifts in [-2, 2], a weight in [-1, 3].</summary>
    /// <remarks>The side's VAD becomes (base + shift) * (1 + weight); all zero is no edit.</remarks>
    public sealed class Edits
    {
        public Edits(double dv = 0.0, double da = 0.0, double dd = 0.0, double weight = 0.0)
        {
            Dv = dv;
            Da = da;
            Dd = dd;
            Weight = weight;
        }

        [JsonProperty("dv")] public double Dv { get; private set; }
        [JsonProperty("da")] public double Da { get; private set; }
        [JsonProperty("dd")] public double Dd { get; private set; }
        [JsonProperty("weight")] public double Weight { get; private set; }
    }

    /// <summary>Region weights in [0, 1] that scale the retargeting outputs (1 = the emotion as is, 0 = off).</summary>
    public sealed class Regions
    {
        public Regions(double brows = 1.0, double eyes = 1.0, double mouth = 1.0, double head = 1.0)
        {
            Brows = brows;
            Eyes = eyes;
            Mouth = mouth;
            Head = head;
        }

        [JsonProperty("brows")] public double Brows { get; private set; }
        [JsonProperty("eyes")] public double Eyes { get; private set; }
        [JsonProperty("mouth")] public double Mouth { get; private set; }
        [JsonProperty("head")] public double Head { get; private set; }
    }

    /// <summary>A retargeting target ("arkit", "vrm", "facs", "head", "mpeg4", "fpa" or a profile's name) with options.
    /// A bare name converts to it: <c>new Output[] { "arkit", new Output("facs", letters: true) }</c>.</summary>
    public sealed class Output
    {
        public Output(string target, string @case = null, string version = null, bool? letters = null)
        {
            if (string.IsNullOrEmpty(target)) throw new ArgumentException("an output needs a target name", "target");
            Target = target;
            Case = @case;
            Version = version;
            Letters = letters;
        }

        [JsonProperty("target")] public string Target { get; private set; }

        /// <summary>arkit: "camel" (Apple's names, the default) or "pascal" (Unreal Live Link's).</summary>
        [JsonProperty("case", NullValueHandling = NullValueHandling.Ignore)] public string Case { get; private set; }

        /// <summary>vrm: "1" (VRM 1.0 presets, the default) or "0" (VRM 0.x names).</summary>
        [JsonProperty("version", NullValueHandling = NullValueHandling.Ignore)] public string Version { get; private set; }

        /// <summary>facs: add the FACS A-E intensity letters.</summary>
        [JsonProperty("letters", NullValueHandling = NullValueHandling.Ignore)] public bool? Letters { get; private set; }

        internal bool IsBare { get { return Case == null && Version == null && Letters == null; } }

        public static implicit operator Output(string target)
        {
            return target == null ? null : new Output(target);
        }
    }

    /// <summary>A (3 x 12) linear map VAD -> FPA: one row of 12 coefficients per VAD axis (Table 1's beta).</summary>
    public sealed class Beta
    {
        [JsonConstructor]
        public Beta(double[] valence, double[] arousal, double[] dominance)
        {
            Valence = valence;
            Arousal = arousal;
            Dominance = dominance;
        }

        [JsonProperty("valence", Required = Required.Always)] public double[] Valence { get; private set; }
        [JsonProperty("arousal", Required = Required.Always)] public double[] Arousal { get; private set; }
        [JsonProperty("dominance", Required = Required.Always)] public double[] Dominance { get; private set; }
    }

    /// <summary>One side of a face: its VAD after edits, inter-face weight and clamping, and its 12 FPAs.</summary>
    public sealed class Side
    {
        [JsonProperty("vad", Required = Required.Always)] public double[] Vad { get; private set; }
        [JsonProperty("fpa", Required = Required.Always)] public double[] Fpa { get; private set; }
    }

    /// <summary>A face. Outputs holds the requested rig targets (null when none were asked for).</summary>
    public sealed class Face
    {
        [JsonProperty("left", Required = Required.Always)] public Side Left { get; private set; }
        [JsonProperty("right", Required = Required.Always)] public Side Right { get; private set; }
        [JsonProperty("outputs")] JObject RawOutputs { get; set; }

        /// <summary>The rig outputs asked for with `outputs`, by target, or null.</summary>
        public Outputs Outputs { get { return RawOutputs == null ? null : new Outputs(RawOutputs); } }
    }

    /// <summary>The rig outputs of a face, an avatar or a stream frame: <c>{target: value}</c> as the service sends them
    /// (docs/retargeting.md), with typed readers for the common shapes.</summary>
    public sealed class Outputs
    {
        public Outputs(JObject raw)
        {
            if (raw == null) throw new ArgumentNullException("raw");
            Raw = raw;
        }

        /// <summary>The JSON as received.</summary>
        public JObject Raw { get; private set; }

        /// <summary>The targets present, in the order asked for.</summary>
        public IEnumerable<string> Targets { get { return Raw.Properties().Select(p => p.Name); } }

        public bool Has(string target)
        {
            return Raw[target] != null;
        }

        /// <summary>A target whose value is flat weights by name (arkit, vrm, mpeg4), in the service's order:
        /// e.g. <c>Weights("arkit")["mouthSmileRight"]</c>, each in [0, 1] for blendshapes.</summary>
        public IDictionary<string, double> Weights(string target)
        {
            var doc = Target(target);
            var weights = new Dictionary<string, double>();
            foreach (var p in doc.Properties())
            {
                if (p.Value.Type != JTokenType.Float && p.Value.Type != JTokenType.Integer)
                    throw new FormatException("output '" + target + "' is not flat weights: '" + p.Name + "' is " + p.Value.Type);
                weights[p.Name] = (double)p.Value;
            }
            return weights;
        }

        /// <summary>The facs target: each action unit's intensity on the character's left and right ("AU12").</summary>
        /// <remarks>An AU the service sends with sides, {"L", "R"} (and "letters" with letters=true), keeps them; one it
        /// sends as a single {"value"} (a head or symmetric AU, which has no side) gets that value on both sides.</remarks>
        public IDictionary<string, FacsIntensity> Facs(string target = "facs")
        {
            var doc = Target(target);
            var units = new Dictionary<string, FacsIntensity>();
            foreach (var p in doc.Properties())
            {
                var unit = p.Value as JObject;
                if (unit == null) continue; // not an action unit
                units[p.Name] = new FacsIntensity(unit);
            }
            return units;
        }

        /// <summary>The head target: pitch, yaw, roll (degrees), translation (m) and the glTF quaternion.</summary>
        public HeadPose Head(string target = "head")
        {
            return Target(target).ToObject<HeadPose>();
        }

        JObject Target(string target)
        {
            var doc = Raw[target] as JObject;
            if (doc == null) throw new KeyNotFoundException("no output '" + target + "'; asked for: " + string.Join(", ", Targets.ToArray()));
            return doc;
        }
    }

    /// <summary>One FACS action unit on each side of the face, in [0, 1], with its A-E letters when asked for.</summary>
    public sealed class FacsIntensity
    {
        internal FacsIntensity(JObject unit)
        {
            var value = unit["value"];
            if (value != null)
            {
                L = R = (double)value;
                Symmetric = true;
                LetterL = LetterR = (string)unit["letter"];
                return;
            }
            if (unit["L"] == null || unit["R"] == null) throw new FormatException("an action unit needs L and R, or a value: " + unit.ToString(Formatting.None));
            L = (double)unit["L"];
            R = (double)unit["R"];
            var letters = unit["letters"] as JObject;
            if (letters != null)
            {
                LetterL = (string)letters["L"];
                LetterR = (string)letters["R"];
            }
        }

        public double L { get; private set; }
        public double R { get; private set; }

        /// <summary>The service sent one value for both sides (an AU without a side).</summary>
        public bool Symmetric { get; private set; }

        /// <summary>FACS letters A-E with `letters: true` (null: inactive, or not asked for).</summary>
        public string LetterL { get; private set; }
        public string LetterR { get; private set; }
    }

    /// <summary>The head target: angles in degrees, translation in metres, quaternion [x, y, z, w] in the glTF frame.</summary>
    public sealed class HeadPose
    {
        [JsonProperty("pitch")] public double Pitch { get; private set; }
        [JsonProperty("yaw")] public double Yaw { get; private set; }
        [JsonProperty("roll")] public double Roll { get; private set; }
        [JsonProperty("translation")] public double[] Translation { get; private set; }
        [JsonProperty("quaternion")] public double[] Quaternion { get; private set; }
    }

    /// <summary>A lexicon entry; Source is "paper" for Table 1's words, else the lexicon's format:file.</summary>
    public sealed class Keyword
    {
        [JsonProperty("keyword", Required = Required.Always)] public string Word { get; private set; }
        [JsonProperty("vad", Required = Required.Always)] public double[] Vad { get; private set; }
        [JsonProperty("source", Required = Required.Always)] public string Source { get; private set; }
    }

    public sealed class Pole
    {
        [JsonProperty("name", Required = Required.Always)] public string Name { get; private set; }
        [JsonProperty("action_units", Required = Required.Always)] public string[] ActionUnits { get; private set; }
    }

    public sealed class Poles
    {
        [JsonProperty("positive", Required = Required.Always)] public Pole Positive { get; private set; }

        /// <summary>Null for the [0, 1] FPAs 5, 6, 11 and 12.</summary>
        [JsonProperty("negative")] public Pole Negative { get; private set; }
    }

    /// <summary>One of the 12 Facial Part Actions: its range, whether its sides may differ, and its poles.</summary>
    public sealed class Part
    {
        [JsonProperty("id", Required = Required.Always)] public int Id { get; private set; }
        [JsonProperty("name", Required = Required.Always)] public string Name { get; private set; }
        [JsonProperty("range", Required = Required.Always)] public double[] Range { get; private set; }
        [JsonProperty("asymmetric", Required = Required.Always)] public bool Asymmetric { get; private set; }
        [JsonProperty("poles", Required = Required.Always)] public Poles Poles { get; private set; }
    }

    /// <summary>The model the service uses: the 12 FPAs, its beta and Eq. 4's default c.</summary>
    public sealed class Model
    {
        [JsonProperty("parts", Required = Required.Always)] public Part[] Parts { get; private set; }
        [JsonProperty("beta", Required = Required.Always)] public Beta Beta { get; private set; }
        [JsonProperty("bias_valence_weight", Required = Required.Always)] public double BiasValenceWeight { get; private set; }
    }

    /// <summary>An emotion with its FPA intensities: a row of Table 1, or one of your own samples for FitAsync.</summary>
    public sealed class Sample
    {
        [JsonConstructor]
        public Sample(string name, double[] vad, double[] fpa)
        {
            Name = name;
            Vad = vad;
            Fpa = fpa;
        }

        [JsonProperty("name", Required = Required.Always)] public string Name { get; private set; }
        [JsonProperty("vad", Required = Required.Always)] public double[] Vad { get; private set; }
        [JsonProperty("fpa", Required = Required.Always)] public double[] Fpa { get; private set; }
    }

    /// <summary>A fitted, normalized beta and, per FPA, the RMS of sample minus prediction.</summary>
    public sealed class FitResult
    {
        [JsonProperty("beta", Required = Required.Always)] public Beta Beta { get; private set; }
        [JsonProperty("residual_rms", Required = Required.Always)] public double[] ResidualRms { get; private set; }
    }

    /// <summary>The answer of /healthz ("ok") or /readyz ("ready", "degraded" or "starting"); Raw has the rest.</summary>
    public sealed class Health
    {
        [JsonProperty("status", Required = Required.Always)] public string Status { get; private set; }
        [JsonExtensionData] IDictionary<string, JToken> Rest { get; set; }

        /// <summary>The other fields (version, hub, stream...), as received.</summary>
        public IDictionary<string, JToken> Raw { get { return Rest ?? new Dictionary<string, JToken>(); } }
    }

    /// <summary>A live avatar's face at T (Unix seconds) and where its motion stands.</summary>
    /// <remarks>Moving is true during a transition or a flow; Until is when it rests (null: a looping flow);
    /// Rev is the revision of its last write; it expires at Expires unless written again.</remarks>
    public sealed class AvatarFace
    {
        [JsonProperty("id", Required = Required.Always)] public string Id { get; private set; }
        [JsonProperty("t", Required = Required.Always)] public double T { get; private set; }
        [JsonProperty("left", Required = Required.Always)] public Side Left { get; private set; }
        [JsonProperty("right", Required = Required.Always)] public Side Right { get; private set; }
        [JsonProperty("moving", Required = Required.Always)] public bool Moving { get; private set; }
        [JsonProperty("until", Required = Required.AllowNull)] public double? Until { get; private set; }
        [JsonProperty("rev", Required = Required.Always)] public long Rev { get; private set; }
        [JsonProperty("expires", Required = Required.Always)] public double Expires { get; private set; }
        [JsonProperty("outputs")] JObject RawOutputs { get; set; }

        /// <summary>The rig outputs asked for with GetAsync(outputs: ...), or null.</summary>
        public Outputs Outputs { get { return RawOutputs == null ? null : new Outputs(RawOutputs); } }
    }

    /// <summary>One live avatar of a listing.</summary>
    public sealed class AvatarSummary
    {
        [JsonProperty("id", Required = Required.Always)] public string Id { get; private set; }
        [JsonProperty("moving", Required = Required.Always)] public bool Moving { get; private set; }
        [JsonProperty("rev", Required = Required.Always)] public long Rev { get; private set; }
        [JsonProperty("expires", Required = Required.Always)] public double Expires { get; private set; }
    }

    /// <summary>A page of live avatars in id order; pass Next as `after` for the next page (null: the last).</summary>
    public sealed class AvatarList
    {
        [JsonProperty("avatars", Required = Required.Always)] public AvatarSummary[] Avatars { get; private set; }
        [JsonProperty("next", Required = Required.AllowNull)] public string Next { get; private set; }

        /// <summary>Live avatars in all, not only on this page.</summary>
        [JsonProperty("count", Required = Required.Always)] public int Count { get; private set; }
    }

    /// <summary>One avatar of a bulk write: its revision and when it rests (null: a looping flow).</summary>
    public sealed class AvatarWrite
    {
        [JsonProperty("rev", Required = Required.Always)] public long Rev { get; private set; }
        [JsonProperty("until", Required = Required.AllowNull)] public double? Until { get; private set; }
    }

    /// <summary>One side of a rendered flow over T frames: T VADs and T x 12 FPAs.</summary>
    public sealed class RenderedSide
    {
        [JsonProperty("vad", Required = Required.Always)] public double[][] Vad { get; private set; }
        [JsonProperty("fpa", Required = Required.Always)] public double[][] Fpa { get; private set; }
    }

    /// <summary>A flow baked into Count frames; frame k is at Start + k / Fps (T[k]), seconds of the flow.</summary>
    public sealed class FlowRender
    {
        [JsonProperty("fps", Required = Required.Always)] public int Fps { get; private set; }
        [JsonProperty("start", Required = Required.Always)] public double Start { get; private set; }
        [JsonProperty("count", Required = Required.Always)] public int Count { get; private set; }
        [JsonProperty("duration", Required = Required.Always)] public double Duration { get; private set; }
        [JsonProperty("t", Required = Required.Always)] public double[] T { get; private set; }
        [JsonProperty("left", Required = Required.Always)] public RenderedSide Left { get; private set; }
        [JsonProperty("right", Required = Required.Always)] public RenderedSide Right { get; private set; }
    }

    /// <summary>The binary render: Count frames of (2, 12) float32, frame-major, left FPA1..12 then right.</summary>
    public sealed class FlowFrames
    {
        internal FlowFrames(int count, int fps, double start, float[] values)
        {
            Count = count;
            Fps = fps;
            Start = start;
            Values = values;
        }

        public int Count { get; private set; }
        public int Fps { get; private set; }
        public double Start { get; private set; }

        /// <summary>Count * 24 floats: frame k, side s (0 left, 1 right), FPA i (0-based) is at k * 24 + s * 12 + i.</summary>
        public float[] Values { get; private set; }

        public float this[int frame, int side, int fpa]
        {
            get { return Values[frame * 24 + side * 12 + fpa]; }
        }
    }
}
