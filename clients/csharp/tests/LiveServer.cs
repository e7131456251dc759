// The live service the tests run against, and scripts run with the Python client (its frame decoder, to compare with).
// ASYMFACE_URL names a running service (the pytest wrapper starts one); without it the fixture starts
// `python -m asymface serve` itself (ASYMFACE_PYTHON, default the repo's .venv). Tests that restart a service
// or need API keys start their own Server on a free 127.0.0.1 port and stop it.
using System;
using System.Collections.Generic;
using System.Diagnostics;
using System.IO;
using System.Linq;
using System.Net;
using System.Net.Http;
using System.Net.Sockets;
using System.Text;
using System.Threading;
using NUnit.Framework;

namespace Asymface.Tests
{
    [SetUpFixture]
    public class LiveServer
    {
        static Server own;

        /// <summary>The base URL of the shared service.</summary>
        public static string Url { get; private set; }

        public static string Repo
        {
            get
            {
                var repo = Environment.GetEnvironmentVariable("ASYMFACE_REPO");
                if (!string.IsNullOrEmpty(repo)) return repo;
                // build/Asymface.Tests.dll sits in clients/csharp/build/
                var here = Path.GetDirectoryName(typeof(LiveServer).Assembly.Location);
                return Path.GetFullPath(Path.Combine(here, "..", "..", ".."));
            }
        }

        public static string Python
        {
            get
            {
                var python = Environment.GetEnvironmentVariable("ASYMFACE_PYTHON");
                return string.IsNullOrEmpty(python) ? Path.Combine(Repo, ".venv", "bin", "python") : python;
            }
        }

        [SetUp]
        public void Start()
        {
            var url = Environment.GetEnvironmentVariable("ASYMFACE_URL");
            if (!string.IsNullOrEmpty(url))
            {
                Url = url.TrimEnd('/');
                return;
            }
            own = Server.Start();
            Url = own.Url;
        }

        [TearDown]
        public void Stop()
        {
            if (own != null) own.Dispose();
        }
    }

    /// <summary>A `python -m asymface serve` process on 127.0.0.1.</summary>
    public sealed class Server : IDisposable
    {
        Process process;
        readonly StringBuilder log = new StringBuilder();

        Server(int port, IDictionary<string, string> env)
        {
            Port = port;
            Env = env ?? new Dictionary<string, string>();
        }

        public int Port { get; private set; }

        public IDictionary<string, string> Env { get; private set; }

        public string Url { get { return "http://127.0.0.1:" + Port; } }

        public static int FreePort()
        {
            var listener = new TcpListener(IPAddress.Loopback, 0);
            listener.Start();
            int port = ((IPEndPoint)listener.LocalEndpoint).Port;
            listener.Stop();
            return port;
        }

        public static Server Start(IDictionary<string, string> env = null, int? port = null)
        {
            var server = new Server(port ?? FreePort(), env);
            server.Run();
            return server;
        }

        /// <summary>Starts the process and waits (at most 30 s) until /healthz answers.</summary>
        public void Run()
        {
            var info = new ProcessStartInfo(LiveServer.Python, "-m asymface serve")
            {
                UseShellExecute = false,
                RedirectStandardOutput = true,
                RedirectStandardError = true,
                WorkingDirectory = LiveServer.Repo,
            };
            info.EnvironmentVariables["ASYMFACE_HOST"] = "127.0.0.1";
            info.EnvironmentVariables["ASYMFACE_PORT"] = Port.ToString();
            info.EnvironmentVariables["ASYMFACE_LOG_LEVEL"] = "warning";
            foreach (var e in Env) info.EnvironmentVariables[e.Key] = e.Value;
            process = Process.Start(info);
            process.OutputDataReceived += (s, e) => { lock (log) log.AppendLine(e.Data); };
            process.ErrorDataReceived += (s, e) => { lock (log) log.AppendLine(e.Data); };
            process.BeginOutputReadLine();
            process.BeginErrorReadLine();
            var deadline = DateTime.UtcNow.AddSeconds(30);
            using (var http = new HttpClient { Timeout = TimeSpan.FromSeconds(1) })
            {
                while (true)
                {
                    if (process.HasExited) throw new InvalidOperationException("the server exited with " + process.ExitCode + ":\n" + Log);
                    try
                    {
                        if (http.GetAsync(Url + "/healthz").Result.StatusCode == HttpStatusCode.OK) return;
                    }
                    catch (AggregateException)
                    {
                        // not listening yet
                    }
                    if (DateTime.UtcNow > deadline) throw new TimeoutException("the server did not answer /healthz within 30 s:\n" + Log);
                    Thread.Sleep(100);
                }
            }
        }

        public string Log { get { lock (log) return log.ToString(); } }

        /// <summary>SIGTERM, as a restart sends it (uvicorn closes streams with 1012), then waits for the exit.</summary>
        public void Stop()
        {
            if (process == null) return;
            if (!process.HasExited)
            {
                using (var kill = Process.Start(new ProcessStartInfo("kill", "-TERM " + process.Id) { UseShellExecute = false }))
                    kill.WaitForExit();
                if (!process.WaitForExit(10000)) process.Kill();
                process.WaitForExit();
            }
            process.Dispose();
            process = null;
        }

        public void Dispose()
        {
            Stop();
        }
    }

    /// <summary>Python scripts run with LiveServer.Python and the Python client's source (clients/python/src).</summary>
    public static class PythonClient
    {
        /// <summary>Runs `script` with sys.argv[1] the client's source directory and `args` after it; its standard
        /// output, or an exception that names `what` and holds its standard error.</summary>
        public static string Run(string what, string script, params string[] args)
        {
            var file = Path.GetTempFileName();
            try
            {
                File.WriteAllText(file, script);
                var src = Path.Combine(LiveServer.Repo, "clients", "python", "src");
                var words = new[] { file, src }.Concat(args).Select(Quote).ToArray();
                var info = new ProcessStartInfo(LiveServer.Python, string.Join(" ", words))
                {
                    UseShellExecute = false,
                    RedirectStandardOutput = true,
                    RedirectStandardError = true,
                };
                using (var p = Process.Start(info))
                {
                    var output = p.StandardOutput.ReadToEnd();
                    var error = p.StandardError.ReadToEnd();
                    if (!p.WaitForExit(30000)) throw new TimeoutException(what + " did not finish");
                    if (p.ExitCode != 0) throw new InvalidOperationException(what + " failed:\n" + error);
                    return output;
                }
            }
            finally
            {
                File.Delete(file);
            }
        }

        static string Quote(string s)
        {
            return "'" + s.Replace("'", "'\\''") + "'";
        }
    }

    /// <summary>The Python client's decoder (asymface_client._frames.decode_binary) run on the same bytes.</summary>
    public static class PythonDecoder
    {
        const string Script = @"
import json, struct, sys
sys.path.insert(0, sys.argv[1])
from asymface_client._frames import decode_binary
data = open(sys.argv[2], 'rb').read()
ids = json.loads(sys.argv[3])
frame = decode_binary(data, ids, arrays=False)
print(frame.seq, struct.pack('<d', frame.t).hex(), frame.skipped, int(frame.changes_only))
for name, (left, right) in frame.avatars.items():
    print(name, struct.pack('<24f', *left, *right).hex())
";

        /// <summary>Lines: "seq t-hex skipped changes_only", then "id 96-byte-hex" per record, in record order.</summary>
        public static string[] Decode(byte[] frame, IList<string> ids)
        {
            var file = Path.GetTempFileName();
            try
            {
                File.WriteAllBytes(file, frame);
                var json = "[" + string.Join(",", ids.Select(i => "\"" + i + "\"").ToArray()) + "]";
                var output = PythonClient.Run("the Python decoder", Script, file, json);
                return output.Split(new[] { '\n' }, StringSplitOptions.RemoveEmptyEntries);
            }
            finally
            {
                File.Delete(file);
            }
        }

        public static string Hex(byte[] bytes)
        {
            return string.Concat(bytes.Select(b => b.ToString("x2")).ToArray());
        }

        public static string Hex(float[] values, int offset, int count)
        {
            var bytes = new byte[count * 4];
            for (int i = 0; i < count; i++)
            {
                var b = BitConverter.GetBytes(values[offset + i]);
                if (!BitConverter.IsLittleEndian) Array.Reverse(b);
                Buffer.BlockCopy(b, 0, bytes, i * 4, 4);
            }
            return Hex(bytes);
        }
    }
}
