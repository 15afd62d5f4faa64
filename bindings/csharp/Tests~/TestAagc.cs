// TestAagc.cs: the bindings scenario (CONVENTIONS.md item 13) through the C# P/Invoke
// bindings, against the Rust runtime's poses written by
// `cargo test -p aagc-tests --test bindings_scenario` (target/tmp/bindings-scenario/), plus
// bad input and threads. Exit status 0 when every check passes.
//
// Build and run from the repository root with mono (tools/check does exactly this):
//   cargo build -p aagc-ffi
//   mcs -unsafe -out:target/debug/TestAagc.exe bindings/csharp/Runtime/Aagc.cs \
//       bindings/csharp/Runtime/AagcFiles.cs 'bindings/csharp/Tests~/TestAagc.cs'
//   LD_LIBRARY_PATH=target/debug mono target/debug/TestAagc.exe [SCENARIO_DIR]
#if !UNITY_5_3_OR_NEWER
using System;
using System.IO;
using System.Threading;
using Aagc;
using Aagc.Files;

public static class TestAagc
{
    // The bindings vs the Rust runtime, max abs difference per float (issue 5).
    const double ScenarioAbsTol = 1e-5;
    const uint Lookahead = 5;
    // Composed f32 quaternions vs the f32 global matrices (24 joints deep at most 8).
    const double UnityAxesTol = 1e-5;
    // Offset and length of the quaternions in a pose record (compared up to sign).
    const int QuatStart = 135 + 216 + 216;
    const int QuatFloats = 96;

    static int failures = 0;

    static void Expect(bool ok, string what)
    {
        Console.WriteLine((ok ? "ok   " : "FAIL ") + what);
        if (!ok)
        {
            failures++;
        }
    }

    static Status StatusOf(Action f, out string message)
    {
        message = "";
        try
        {
            f();
        }
        catch (AagcException e)
        {
            message = e.NativeMessage;
            return e.Status;
        }
        return Status.Ok;
    }

    static Status PushStatus(Session s, AagcFrame f, out string message)
    {
        return StatusOf(() => { AagcPose p; s.Push(ref f, out p); }, out message);
    }

    static unsafe bool SameBytes(AagcPose a, AagcPose b)
    {
        byte* pa = (byte*)&a;
        byte* pb = (byte*)&b;
        for (int i = 0; i < sizeof(AagcPose); ++i)
        {
            if (pa[i] != pb[i])
            {
                return false;
            }
        }
        return true;
    }

    static Status StatusOf(Action f)
    {
        string m;
        return StatusOf(f, out m);
    }

    sealed class Streamed
    {
        public AagcPose[] Poses;
        public int FromPush;
        public bool NoneFirst = true;
    }

    static Streamed Stream(Session s, Sequence seq, Func<int, AagcFrame> frameAt)
    {
        var list = new System.Collections.Generic.List<AagcPose>();
        var r = new Streamed();
        for (int t = 0; t < seq.Frames; ++t)
        {
            AagcFrame f = frameAt(t);
            AagcPose p;
            bool has = s.Push(ref f, out p);
            if (has)
            {
                list.Add(p);
            }
            if ((t < Lookahead) == has)
            {
                r.NoneFirst = false;
            }
        }
        r.FromPush = list.Count;
        list.AddRange(s.Flush());
        r.Poses = list.ToArray();
        return r;
    }

    static Streamed Stream(Session s, Sequence seq)
    {
        return Stream(s, seq, seq.Frame);
    }

    // Max abs difference over every field (quaternions up to sign), the root's included; -1 on
    // a count or frame mismatch or a pose without its root (the scenario model has a
    // root-motion head).
    static double MaxDiff(AagcPose[] got, float[][] want)
    {
        if (got.Length != want.Length)
        {
            return -1.0;
        }
        double worst = 0.0;
        for (int i = 0; i < got.Length; ++i)
        {
            if (got[i].Frame != (ulong)i || got[i].HasRoot != 1)
            {
                return -1.0;
            }
            float[] g = Reader.Flatten(got[i]);
            float[] w = want[i];
            for (int j = 0; j < g.Length; ++j)
            {
                if (j >= QuatStart && j < QuatStart + QuatFloats)
                {
                    continue;
                }
                worst = Math.Max(worst, Math.Abs((double)g[j] - w[j]));
            }
            for (int q = 0; q < 24; ++q)
            {
                double plus = 0.0, minus = 0.0;
                for (int c = 0; c < 4; ++c)
                {
                    int j = QuatStart + 4 * q + c;
                    plus = Math.Max(plus, Math.Abs((double)g[j] - w[j]));
                    minus = Math.Max(minus, Math.Abs((double)g[j] + w[j]));
                }
                worst = Math.Max(worst, Math.Min(plus, minus));
            }
        }
        return worst;
    }

    static float[] QuatToMatrix(float[] q, int o)
    {
        double w = q[o], x = q[o + 1], y = q[o + 2], z = q[o + 3];
        double n = Math.Sqrt(w * w + x * x + y * y + z * z);
        w /= n; x /= n; y /= n; z /= n;
        double[] r = {
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y) };
        float[] m = new float[9];
        for (int i = 0; i < 9; ++i)
        {
            m[i] = (float)r[i];
        }
        return m;
    }

    // Hamilton product of quaternions in x, y, z, w order (Unity's Quaternion * operator).
    static double[] Mul(double[] a, double[] b)
    {
        return new double[] {
            a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1],
            a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
            a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3],
            a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2] };
    }

    // What AagcAvatar does, without Unity: the local quaternions converted with
    // Smpl.ToUnityXyzw and composed along Smpl.Parents must equal S G S for every joint's
    // global matrix G (S = diag(-1, 1, 1)). Returns the max abs matrix difference.
    static unsafe double UnityConversionError(AagcPose[] poses)
    {
        double worst = 0.0;
        foreach (AagcPose p in poses)
        {
            var world = new double[24][];
            for (int j = 0; j < 24; ++j)
            {
                float* q = p.LocalQuatWxyz + 4 * j;
                float ux, uy, uz, uw;
                Smpl.ToUnityXyzw(q[0], q[1], q[2], q[3], out ux, out uy, out uz, out uw);
                double[] local = { ux, uy, uz, uw };
                world[j] = Smpl.Parents[j] < 0 ? local : Mul(world[Smpl.Parents[j]], local);
                float[] m = QuatToMatrix(new float[] { (float)world[j][3], (float)world[j][0], (float)world[j][1], (float)world[j][2] }, 0);
                for (int r = 0; r < 3; ++r)
                {
                    for (int c = 0; c < 3; ++c)
                    {
                        double sgs = (r == 0 ? -1 : 1) * (c == 0 ? -1 : 1) * p.Global[9 * j + 3 * r + c];
                        worst = Math.Max(worst, Math.Abs(m[3 * r + c] - sgs));
                    }
                }
            }
        }
        return worst;
    }

    static unsafe int Main(string[] args)
    {
        string dir = args.Length > 0 ? args[0] : "target/tmp/bindings-scenario";
        if (!File.Exists(Path.Combine(dir, "model.onnx")))
        {
            Console.Error.WriteLine(dir + "/model.onnx not found: run `cargo test -p aagc-tests --test bindings_scenario`");
            return 2;
        }
        try
        {
            Expect(Library.Version == "0.1.0", "version " + Library.Version);
            Expect(Library.StatusName(Status.BadValue) == "AAGC_BAD_VALUE", "status name");
            Expect(sizeof(AagcFrame) == 292 && sizeof(AagcPose) == 2984 && sizeof(ModelInfo) == 32 &&
                   sizeof(CalibrationOptions) == 64 && sizeof(Heading) == 104 && sizeof(CalibrationParts) == 648,
                   "struct sizes match the C layouts");

            using (var model = new Model(Path.Combine(dir, "model.onnx")))
            {
                ModelInfo info = model.Info;
                Expect(info.Hidden == 64 && info.Layers == 2 && info.Nodes == 15 && info.Bidirectional == 1 && info.Fps == 60.0 &&
                       info.HasRoot == 1,
                       "model info: hidden 64, 2 layers, 15 nodes, bidirectional, 60 fps, a root-motion head");
                Sequence seq = Reader.ReadSequence(Path.Combine(dir, "frames.bin"));
                Poses expected = Reader.ReadPoses(Path.Combine(dir, "expected.bin"));

                using (var s = new Session(model, Lookahead))
                {
                    Expect(s.LatencyFrames == Lookahead && Math.Abs(s.LatencySeconds - Lookahead / 60.0) < 1e-12, "latency 5 frames");
                    Streamed a = Stream(s, seq);
                    double err = MaxDiff(a.Poses, expected.Records);
                    Console.WriteLine("c# scenario: {0} poses, max abs diff vs Rust {1:e2}", a.Poses.Length, err);
                    Expect(err >= 0.0 && err < ScenarioAbsTol, "scenario (quaternions) equals Rust within 1e-5");
                    Expect(a.NoneFirst && a.FromPush == expected.FromPush, "no pose for the first 5 pushes, then one per push");
                    AagcPose last = a.Poses[a.Poses.Length - 1];
                    double moved;
                    unsafe
                    {
                        moved = Math.Sqrt(last.Translation[0] * last.Translation[0] + last.Translation[1] * last.Translation[1] +
                                          last.Translation[2] * last.Translation[2]);
                    }
                    Expect(moved > 0.05, string.Format("the root moves ({0:f3} m)", moved));
                    double conv = UnityConversionError(a.Poses);
                    Expect(conv < UnityAxesTol, string.Format("SMPL -> Unity: converted locals compose to S G S ({0:e2})", conv));
                    string msg;
                    Expect(PushStatus(s, seq.Frame(0), out msg) == Status.WrongState && msg.Length > 0,
                           "push after flush: WRONG_STATE (" + msg + ")");
                    s.Reset();
                    Streamed b = Stream(s, seq);
                    var flat = new float[a.Poses.Length][];
                    for (int i = 0; i < flat.Length; ++i)
                    {
                        flat[i] = Reader.Flatten(a.Poses[i]);
                    }
                    Expect(MaxDiff(b.Poses, flat) == 0.0, "reset: same poses bit for bit");
                }

                using (var s = new Session(model, Lookahead))
                {
                    Streamed c = Stream(s, seq, t => {
                        float[] mats = new float[54];
                        for (int k = 0; k < 6; ++k)
                        {
                            Array.Copy(QuatToMatrix(seq.Orientation, (t * 6 + k) * 4), 0, mats, 9 * k, 9);
                        }
                        return AagcFrame.From(OrientationKind.Matrix, mats, 0, seq.Acceleration, t * 18);
                    });
                    double err = MaxDiff(c.Poses, expected.Records);
                    Expect(err >= 0.0 && err < ScenarioAbsTol, "scenario (matrices) equals Rust within 1e-5");
                }

                // Calibration scenario; then the same calibration restored from its parts.
                {
                    Sequence align = Reader.ReadSequence(Path.Combine(dir, "calib_align.bin"));
                    Sequence held = Reader.ReadSequence(Path.Combine(dir, "calib_held.bin"));
                    Sequence raw = Reader.ReadSequence(Path.Combine(dir, "calib_raw.bin"));
                    Poses cref = Reader.ReadPoses(Path.Combine(dir, "expected_calibrated.bin"));
                    using (var cal = new Calibration())
                    using (var s = new Session(model, Lookahead))
                    {
                        Expect(StatusOf(() => s.SetCalibration(cal)) == Status.WrongState, "unfinished calibration: WRONG_STATE");
                        for (int t = 0; t < align.Frames; ++t)
                        {
                            cal.AddAlignmentFrame(align.Frame(t));
                        }
                        for (int t = 0; t < held.Frames; ++t)
                        {
                            cal.AddHeldFrame(held.Frame(t), HeldPose.TPose);
                        }
                        Expect(!cal.IsFinished, "not finished before Finish");
                        cal.Finish(Heading.AlignedSensor(0));
                        s.SetCalibration(cal);
                        double err = MaxDiff(Stream(s, raw).Poses, cref.Records);
                        Console.WriteLine("c# calibrated scenario: max abs diff vs Rust {0:e2}", err);
                        Expect(err >= 0.0 && err < ScenarioAbsTol, "calibrated scenario equals Rust within 1e-5");
                        using (var restored = Calibration.FromParts(cal.Parts, CalibrationOptions.Defaults()))
                        using (var s2 = new Session(model, Lookahead))
                        {
                            s2.SetCalibration(restored);
                            double e2 = MaxDiff(Stream(s2, raw).Poses, cref.Records);
                            Expect(e2 >= 0.0 && e2 < ScenarioAbsTol, "calibration restored from its parts: same poses");
                        }
                    }
                }

                // A model from memory streams as the model from its file, byte for byte.
                {
                    byte[] bytes = File.ReadAllBytes(Path.Combine(dir, "model.onnx"));
                    using (var mem = Model.FromBytes(bytes))
                    using (var fs = new Session(model, Lookahead))
                    using (var ms = new Session(mem, Lookahead))
                    {
                        for (int i = 0; i < bytes.Length; ++i)
                        {
                            bytes[i] = 0xAA;
                        }
                        AagcPose[] x = Stream(fs, seq).Poses, y = Stream(ms, seq).Poses;
                        bool same = x.Length == y.Length && x.Length > 0;
                        for (int i = 0; same && i < x.Length; ++i)
                        {
                            same = SameBytes(x[i], y[i]);
                        }
                        Expect(same, "model from memory: the same poses as from its file");
                    }
                    string msg;
                    Expect(StatusOf(() => Model.FromBytes(new byte[] { 7, 7, 7 }), out msg) == Status.BadModel && msg.Contains("<memory>"),
                           "junk bytes: BAD_MODEL (" + msg + ")");
                    // bf16 weights: close to the f32 poses, not equal to them.
                    using (var half = new Model(Path.Combine(dir, "model.onnx"), Precision.Bf16))
                    using (var fs = new Session(model, Lookahead))
                    using (var hs = new Session(half, Lookahead))
                    {
                        AagcPose[] x = Stream(fs, seq).Poses, y = Stream(hs, seq).Poses;
                        var want = new float[x.Length][];
                        for (int i = 0; i < x.Length; ++i)
                        {
                            want[i] = Reader.Flatten(x[i]);
                        }
                        double worst = MaxDiff(y, want);
                        Expect(x.Length == y.Length && worst > 0.0 && worst < 5e-2,
                               "bf16 weights: poses within 5e-2 of f32 (every entry) and not equal (" + worst + ")");
                    }
                    Expect(StatusOf(() => new Model(Path.Combine(dir, "model.onnx"), (Precision)9), out msg) == Status.BadValue && msg.Contains("`precision` = 9"),
                           "precision 9: BAD_VALUE (" + msg + ")");
                }

                // An offline run equals a session whose lookahead covers the stream.
                {
                    AagcFrame[] frames = new AagcFrame[seq.Frames];
                    for (int i = 0; i < seq.Frames; ++i)
                    {
                        frames[i] = seq.Frame(i);
                    }
                    AagcPose[] offline = model.Run(frames);
                    using (var full = new Session(model, (uint)seq.Frames))
                    {
                        AagcPose[] streamed = Stream(full, seq).Poses;
                        var want = new float[streamed.Length][];
                        for (int i = 0; i < streamed.Length; ++i)
                        {
                            want[i] = Reader.Flatten(streamed[i]);
                        }
                        double worst = MaxDiff(offline, want);
                        Expect(offline.Length == seq.Frames && worst >= 0.0 && worst < ScenarioAbsTol,
                               "Model.Run equals a session covering the stream within 1e-5 (" + worst + ")");
                    }
                    AagcFrame badFrame = frames[6];
                    badFrame.Acceleration[0] = float.NaN;
                    frames[6] = badFrame;
                    string msg;
                    Expect(StatusOf(() => model.Run(frames), out msg) == Status.BadValue && msg.Contains("frames[6]"),
                           "Model.Run with a bad frame: BAD_VALUE (" + msg + ")");
                }

                // Timestamped samples at 120 Hz (each frame on the 60 Hz grid and again
                // between): the poses of untimed pushes byte for byte; a sample from the past
                // is refused.
                {
                    using (var us = new Session(model, Lookahead))
                    using (var ts = new Session(model, Lookahead))
                    {
                        AagcPose[] want = Stream(us, seq).Poses;
                        var got = new System.Collections.Generic.List<AagcPose>();
                        for (int i = 0; i < seq.Frames; ++i)
                        {
                            AagcFrame f = seq.Frame(i);
                            double t = 10.0 + i / 60.0;
                            got.AddRange(ts.PushAt(t, ref f));
                            if (i + 1 < seq.Frames)
                            {
                                got.AddRange(ts.PushAt(t + 1.0 / 120.0, ref f));
                            }
                        }
                        got.AddRange(ts.Flush());
                        bool same = got.Count == want.Length && want.Length > 0;
                        for (int i = 0; same && i < want.Length; ++i)
                        {
                            same = SameBytes(got[i], want[i]);
                        }
                        Expect(same, "120 Hz timestamped samples: the poses of untimed pushes byte for byte");
                        AagcFrame f0 = seq.Frame(0), f1 = seq.Frame(1);
                        string msg;
                        Expect(StatusOf(() => ts.PushAt(0.0, ref f0), out msg) == Status.WrongState,
                               "push_at after flush: WRONG_STATE (" + msg + ")");
                        ts.Reset();
                        ts.PushAt(1.0, ref f0);
                        Expect(StatusOf(() => ts.PushAt(0.5, ref f1), out msg) == Status.BadValue && msg.Contains("before the previous sample"),
                               "a sample from the past: BAD_VALUE (" + msg + ")");
                        Expect(StatusOf(() => ts.SetMaxGap(0.0), out msg) == Status.BadValue,
                               "max gap 0: BAD_VALUE (" + msg + ")");
                    }
                }

                // A batched push of three sessions (lookaheads 5, 0, 2; streams shifted)
                // equals separate pushes byte for byte; a bad frame names its index.
                {
                    uint[] looks = { Lookahead, 0, 2 };
                    int[] shift = { 0, 3, 5 };
                    var alone = new Session[3];
                    var together = new Session[3];
                    for (int k = 0; k < 3; ++k)
                    {
                        alone[k] = new Session(model, looks[k]);
                        together[k] = new Session(model, looks[k]);
                    }
                    bool same = true;
                    int count = 0;
                    var batchPoses = new AagcPose[3];
                    for (int t = 0; t < seq.Frames; ++t)
                    {
                        var frames = new AagcFrame[3];
                        for (int k = 0; k < 3; ++k)
                        {
                            frames[k] = seq.Frame((t + shift[k]) % seq.Frames);
                        }
                        bool[] filled = Session.PushMany(together, frames, batchPoses);
                        for (int k = 0; k < 3; ++k)
                        {
                            AagcPose want;
                            bool has = alone[k].Push(ref frames[k], out want);
                            same &= has == filled[k] && (!has || SameBytes(want, batchPoses[k]));
                            count += has ? 1 : 0;
                        }
                    }
                    Expect(same && count > 0, "batched push of 3 sessions equals separate pushes byte for byte");
                    AagcFrame nan = seq.Frame(0);
                    nan.Acceleration[6] = float.NaN;
                    var bad = new AagcFrame[] { seq.Frame(0), nan, seq.Frame(0) };
                    string msg;
                    Expect(StatusOf(() => Session.PushMany(together, bad, batchPoses), out msg) == Status.BadValue && msg.Contains("frames[1]"),
                           "batched push with a bad frame: BAD_VALUE (" + msg + ")");
                    bool ends = true;
                    for (int k = 0; k < 3; ++k)
                    {
                        AagcPose[] a = alone[k].Flush(), b = together[k].Flush();
                        ends &= a.Length == looks[k] && a.Length == b.Length;
                        for (int i = 0; ends && i < a.Length; ++i)
                        {
                            ends &= SameBytes(a[i], b[i]);
                        }
                        alone[k].Dispose();
                        together[k].Dispose();
                    }
                    Expect(ends, "a refused batch changed no session (flushed ends equal)");
                }

                // Bad input: a status and a message, and the frame is not consumed.
                using (var s = new Session(model, 0))
                {
                    string msg;
                    AagcFrame f = seq.Frame(0);
                    f.Orientation[9 * 2 + 1] = float.NaN;
                    Expect(PushStatus(s, f, out msg) == Status.BadValue && msg.Contains("sensor 2"),
                           "NaN quaternion: BAD_VALUE (" + msg + ")");
                    f = seq.Frame(0);
                    for (int c = 0; c < 4; ++c)
                    {
                        f.Orientation[9 * 3 + c] *= 1.01f;
                    }
                    Expect(PushStatus(s, f, out msg) == Status.BadValue, "non-unit quaternion: BAD_VALUE");
                    f = seq.Frame(0);
                    f.Acceleration[15] = float.PositiveInfinity;
                    Expect(PushStatus(s, f, out msg) == Status.BadValue, "Inf acceleration: BAD_VALUE");
                    f = seq.Frame(0);
                    f.OrientationKind = 7;
                    Expect(PushStatus(s, f, out msg) == Status.BadValue, "unknown orientation kind: BAD_VALUE");
                    Expect(StatusOf(() => AagcFrame.FromQuaternions(new float[23], new float[18])) == Status.BadLength, "short array: BAD_LENGTH");
                    AagcFrame good = seq.Frame(0);
                    AagcPose q;
                    Expect(s.Pending == 0 && s.Push(ref good, out q), "bad frames were not consumed");
                }
                {
                    string msg;
                    Expect(StatusOf(() => new Model(Path.Combine(dir, "missing.onnx")), out msg) == Status.Io, "missing model file: IO (" + msg + ")");
                    Expect(StatusOf(() => new Model(Path.Combine(dir, "frames.bin")), out msg) == Status.BadModel, "not a model: BAD_MODEL (" + msg + ")");
                    var opts = CalibrationOptions.Defaults();
                    opts.Up[0] = 0; opts.Up[1] = 0; opts.Up[2] = 0;
                    Expect(StatusOf(() => new Calibration(opts), out msg) == Status.BadValue, "zero up: BAD_VALUE (" + msg + ")");
                    var disposed = new Session(model, 0);
                    disposed.Dispose();
                    bool threw = false;
                    try { disposed.Reset(); } catch (ObjectDisposedException) { threw = true; }
                    Expect(threw, "disposed session: ObjectDisposedException");
                }

                // Many sessions on many threads, one model.
                {
                    var errs = new double[4];
                    var threads = new Thread[errs.Length];
                    for (int i = 0; i < threads.Length; ++i)
                    {
                        int k = i;
                        threads[i] = new Thread(() => {
                            try
                            {
                                using (var s = new Session(model, Lookahead))
                                {
                                    errs[k] = MaxDiff(Stream(s, seq).Poses, expected.Records);
                                }
                            }
                            catch (Exception)
                            {
                                errs[k] = -1.0;
                            }
                        });
                        threads[i].Start();
                    }
                    bool all = true;
                    for (int i = 0; i < threads.Length; ++i)
                    {
                        threads[i].Join();
                        all &= errs[i] >= 0.0 && errs[i] < ScenarioAbsTol;
                    }
                    Expect(all, "4 sessions on 4 threads equal Rust within 1e-5");
                }
            }
        }
        catch (Exception e)
        {
            Console.WriteLine("FAIL unexpected exception: " + e);
            failures++;
        }
        Console.WriteLine("{0}: {1} failure(s)", failures == 0 ? "passed" : "FAILED", failures);
        return failures == 0 ? 0 : 1;
    }
}
#endif
