// Avatar: a handle on one live avatar of a client (PUT, GET and DELETE /v1/avatars/{id}, PUT .../flow);
// Avatars: all of them (GET and PUT /v1/avatars). A handle holds only its client and id; nothing is sent
// until a method is called. Writes are retried after a 503 as the Python client retries them.
using System;
using System.Collections.Generic;
using System.Text.RegularExpressions;
using System.Threading;
using System.Threading.Tasks;
using Newtonsoft.Json.Linq;

namespace Asymface
{
    /// <summary>A live avatar, by id: SetAsync a target, PlayAsync a flow, GetAsync its face, DeleteAsync it.</summary>
    /// <remarks>A 503 (hub_unavailable) means the write may or may not have been applied. Set, play and delete are
    /// idempotent in their end state, so the client retries them (3 attempts by default, within 10 s); one that
    /// still raises ServiceUnavailableException may have landed or not: write again to be sure.</remarks>
    public sealed class Avatar
    {
        internal static readonly Regex IdPattern = new Regex("^[A-Za-z0-9_.-]{1,64}$");
        readonly AsymfaceClient client;

        internal Avatar(AsymfaceClient client, string id)
        {
            if (id == null) throw new ArgumentNullException("id");
            this.client = client;
            Id = id;
        }

        public string Id { get; private set; }

        string Path { get { return "/v1/avatars/" + Uri.EscapeDataString(Id); } }

        public override string ToString()
        {
            return "<Avatar " + Id + ">";
        }

        /// <summary>PUT /v1/avatars/{id}: move from the face shown now to this one over `transitionS` seconds.</summary>
        /// <remarks>The emotion arguments are those of FaceAsync; `ease` is linear, smooth, cubic or step. An avatar
        /// nobody has set starts from the neutral face. Returns its face at the write's time.</remarks>
        public Task<AvatarFace> SetAsync(
            Emotion left,
            Emotion right = null,
            Edits leftEdits = null,
            Edits rightEdits = null,
            Edits bothEdits = null,
            double interFace = 0.0,
            double bias = 0.0,
            double? biasValenceWeight = null,
            string symmetricSource = SymmetricSource.Left,
            double transitionS = 0.5,
            string ease = Ease.Smooth,
            Regions regions = null,
            bool? speaking = null,
            CancellationToken cancellationToken = default(CancellationToken))
        {
            var target = new AvatarTarget(left, right, leftEdits, rightEdits, bothEdits, interFace, bias,
                biasValenceWeight, symmetricSource, transitionS, ease, regions, speaking);
            return SetAsync(target, cancellationToken);
        }

        /// <summary>PUT /v1/avatars/{id} with a target built beforehand.</summary>
        public Task<AvatarFace> SetAsync(AvatarTarget target, CancellationToken cancellationToken = default(CancellationToken))
        {
            // Idempotent as PUT is: a repeat restarts the same transition toward the same target.
            return client.SendJsonAsync<AvatarFace>(new AsymfaceClient.Call("PUT", Path, target.ToJson()), cancellationToken);
        }

        /// <summary>PUT /v1/avatars/{id}/flow: play `flow` (the wire's flow document) from now, faded in.</summary>
        /// <remarks>`loop` null keeps the flow's own; a flow that does not loop holds its last face.</remarks>
        public Task<AvatarFace> PlayAsync(
            object flow,
            bool? loop = null,
            double transitionS = 0.5,
            string ease = Ease.Smooth,
            double? biasValenceWeight = null,
            string symmetricSource = SymmetricSource.Left,
            CancellationToken cancellationToken = default(CancellationToken))
        {
            var body = new JObject { { "flow", Wire.Flow(flow) }, { "transition_s", transitionS }, { "ease", ease } };
            if (loop.HasValue) body["loop"] = loop.Value;
            Wire.Mapping(body, biasValenceWeight, symmetricSource);
            return client.SendJsonAsync<AvatarFace>(new AsymfaceClient.Call("PUT", Path + "/flow", body), cancellationToken);
        }

        /// <summary>GET /v1/avatars/{id}: its face now at the service's clock, or at Unix time `at`.</summary>
        /// <remarks>`outputs` names rig targets ("arkit", "facs", ...) to add, scaled by the avatar's stored layering.</remarks>
        public Task<AvatarFace> GetAsync(double? at = null, IEnumerable<string> outputs = null, CancellationToken cancellationToken = default(CancellationToken))
        {
            var q = new Query();
            if (at.HasValue) q.Add("at", at.Value);
            q.AddNames("outputs", outputs);
            return client.SendJsonAsync<AvatarFace>(new AsymfaceClient.Call("GET", Path + q, null), cancellationToken);
        }

        /// <summary>DELETE /v1/avatars/{id}: subscribers see the neutral face from then on.</summary>
        /// <remarks>An avatar that does not exist raises InvalidRequestException (404 unknown_avatar), unless an earlier
        /// attempt of this call may have deleted it (a 503 or a lost answer): then the 404 is success.</remarks>
        public async Task DeleteAsync(CancellationToken cancellationToken = default(CancellationToken))
        {
            var call = new AsymfaceClient.Call("DELETE", Path, null) { AnswersAfterUnknown = new[] { 404 } };
            await client.SendAsync(call, cancellationToken).ConfigureAwait(false);
        }
    }

    /// <summary>A client's live avatars: ListAsync for a page of them, PutManyAsync to write many at once.</summary>
    public sealed class Avatars
    {
        readonly AsymfaceClient client;

        internal Avatars(AsymfaceClient client)
        {
            this.client = client;
        }

        /// <summary>GET /v1/avatars: a page of live avatar ids starting with `prefix`, in order, after `after`.</summary>
        /// <remarks>`limit` is 1..1000 (null: the service's 100); the page's Next goes into `after` for the next one.</remarks>
        public Task<AvatarList> ListAsync(string prefix = "", string after = "", int? limit = null, CancellationToken cancellationToken = default(CancellationToken))
        {
            var q = new Query();
            if (!string.IsNullOrEmpty(prefix)) q.Add("prefix", prefix);
            if (!string.IsNullOrEmpty(after)) q.Add("after", after);
            if (limit.HasValue) q.Add("limit", limit.Value);
            return client.SendJsonAsync<AvatarList>(new AsymfaceClient.Call("GET", "/v1/avatars" + q, null), cancellationToken);
        }

        /// <summary>Every page of ListAsync, following Next: all live avatars with `prefix`, in id order.</summary>
        public async Task<IList<AvatarSummary>> ListAllAsync(string prefix = "", int? limit = null, CancellationToken cancellationToken = default(CancellationToken))
        {
            var all = new List<AvatarSummary>();
            string after = "";
            while (true)
            {
                var page = await ListAsync(prefix, after, limit, cancellationToken).ConfigureAwait(false);
                all.AddRange(page.Avatars);
                if (page.Next == null) return all;
                after = page.Next;
            }
        }

        /// <summary>PUT /v1/avatars: every avatar of `targets` (id -> target) moves as SetAsync moves one, in ONE write.</summary>
        /// <remarks>A target is an AvatarTarget, or a keyword or VAD (both sides, SetAsync's defaults). The service checks
        /// every one before it writes any (a bad one raises InvalidRequestException naming its id, and nothing is
        /// written), and refuses the whole write (409) past its limit of live avatars. Retried after a 503 as SetAsync
        /// is: the whole write landed or none of it. Returns each avatar's revision and rest time, by id.</remarks>
        public async Task<IDictionary<string, AvatarWrite>> PutManyAsync(IEnumerable<KeyValuePair<string, AvatarTarget>> targets, CancellationToken cancellationToken = default(CancellationToken))
        {
            var avatars = new JObject();
            foreach (var t in targets) avatars[t.Key] = t.Value.ToJson();
            var call = new AsymfaceClient.Call("PUT", "/v1/avatars", new JObject { { "avatars", avatars } }) { Field = "avatars" };
            return await client.SendJsonAsync<Dictionary<string, AvatarWrite>>(call, cancellationToken).ConfigureAwait(false);
        }
    }
}
