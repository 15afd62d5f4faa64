// StreamClip.cs: streams a prepared real clip through a libaagc session (C# P/Invoke
// bindings) and prints per-frame and mean pose error (Ang Err: mean angle over the 15 nodes,
// degrees; Pos Err: mean position error over the 15 node joints, cm; the paper's definitions).
//
// Build and run from the repository root with mono:
//   cargo build --release -p aagc-cli -p aagc-ffi   # target/release/aagc, libaagc.so
//   target/release/aagc prepare ../shared/data/mocap/cmu/131_01.bvh --out target/examples/prepared
//   target/release/aagc infer --model models/aagc-medium.onnx --input target/examples/prepared --stream-file target/examples/clip.bin
//                                                    # CMU 131_01: virtual IMUs and ground truth
//   mcs -unsafe -out:target/release/StreamClip.exe bindings/csharp/Runtime/Aagc.cs \
//       bindings/csharp/Runtime/AagcFiles.cs examples/csharp/StreamClip.cs
//   LD_LIBRARY_PATH=target/release mono target/release/StreamClip.exe [MODEL] [CLIP] [LOOKAHEAD]
// Defaults: models/aagc-medium.onnx (the shipped model: about 11 degrees Ang Err, 5 cm Pos Err
// on this clip of a subject it was not trained on), target/examples/clip.bin (any stream file
// that `aagc infer --stream-file` writes from a prepared sequence, which holds the ground truth),
// lookahead 5. The same with CMake: examples/cmake/CMakeLists.txt (find_package(aagc)).
using System;
using System.Collections.Generic;
using Aagc;
using Aagc.Files;

public static class StreamClip
{
    static readonly List<double> Ang = new List<double>();
    static readonly List<double> Pos = new List<double>();

    // Geodesic angle between row-major rotations a[ao..ao+9] and b[bo..bo+9], degrees.
    static unsafe double AngleDeg(float* a, float[] b, int bo)
    {
        double tr = 0.0;
        for (int i = 0; i < 9; ++i)
        {
            tr += (double)a[i] * b[bo + i];
        }
        double c = Math.Max(-1.0, Math.Min(1.0, (tr - 1.0) / 2.0));
        return Math.Acos(c) * 180.0 / Math.PI;
    }

    static unsafe void Report(AagcPose p, Sequence clip)
    {
        int t = (int)p.Frame;
        double ang = 0.0, pos = 0.0;
        for (int n = 0; n < 15; ++n)
        {
            ang += AngleDeg(p.Nodes + 9 * n, clip.Nodes, (t * 15 + n) * 9);
            int j = Library.NodeJoints[n];
            double d2 = 0.0;
            for (int c = 0; c < 3; ++c)
            {
                double d = (double)p.Positions[3 * j + c] - clip.Positions[(t * 24 + j) * 3 + c];
                d2 += d * d;
            }
            pos += Math.Sqrt(d2);
        }
        Ang.Add(ang / 15.0);
        Pos.Add(100.0 * pos / 15.0);
        Console.WriteLine("frame {0,5}  Ang Err {1,8:F3} deg  Pos Err {2,8:F3} cm", t, Ang[Ang.Count - 1], Pos[Pos.Count - 1]);
    }

    static double Mean(List<double> v)
    {
        double s = 0.0;
        foreach (double x in v) s += x;
        return s / v.Count;
    }

    static int Main(string[] args)
    {
        try
        {
            return Run(args);
        }
        catch (System.IO.IOException e)
        {
            Console.Error.WriteLine("error: " + e.Message + " (write a clip with `aagc infer --stream-file`: see the top of examples/csharp/StreamClip.cs)");
        }
        catch (AagcException e)
        {
            Console.Error.WriteLine("error: " + e.Message);
        }
        catch (FormatException e)
        {
            Console.Error.WriteLine("error: LOOKAHEAD: " + e.Message);
        }
        return 1;
    }

    static int Run(string[] args)
    {
        string modelPath = args.Length > 0 ? args[0] : "models/aagc-medium.onnx";
        string clipPath = args.Length > 1 ? args[1] : "target/examples/clip.bin";
        uint lookahead = args.Length > 2 ? uint.Parse(args[2]) : 5;
        Sequence clip = Reader.ReadSequence(clipPath);
        if (!clip.HasTruth)
        {
            Console.Error.WriteLine(clipPath + " has no ground truth");
            return 1;
        }
        using (var model = new Model(modelPath))
        using (var session = new Session(model, lookahead))
        {
            Console.WriteLine("model {0}: hidden {1}; clip {2}: {3} frames; lookahead {4} ({5:F1} ms)",
                modelPath, model.Info.Hidden, clipPath, clip.Frames, lookahead, session.LatencySeconds * 1000.0);
            for (int t = 0; t < clip.Frames; ++t)
            {
                AagcFrame f = clip.Frame(t);
                AagcPose p;
                if (session.Push(ref f, out p))
                {
                    Report(p, clip);
                }
            }
            foreach (AagcPose p in session.Flush())
            {
                Report(p, clip);
            }
        }
        Console.WriteLine("mean over {0} frames: Ang Err {1:F3} deg, Pos Err {2:F3} cm", Ang.Count, Mean(Ang), Mean(Pos));
        return 0;
    }
}
