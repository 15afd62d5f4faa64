// AagcFiles.cs: readers of the stream files `aagc infer --stream-file` writes (and the pose
// files of the bindings scenario, tests/tests/bindings_scenario.rs; layouts in
// bindings/README.md). Used by the mono test (Tests~/TestAagc.cs), examples/csharp and the
// Unity sample Samples~/StreamPlayback (from a TextAsset's bytes).
//
// Sequence (stream) file: magic "AAGCSEQ1", u32 frames T, u32 orientation kind (0 wxyz, 1
// matrix), u32 has-truth, u32 reserved; f32 orientation[T][6][4|9], f32 acceleration[T][6][3],
// with truth f32 nodes[T][15][9] and f32 positions[T][24][3].
// Pose file: magic "AAGCPOS2", u32 poses N, u32 lookahead, u32 frames pushed, u32 poses from
// push; N records of 743 f32 (the float fields of AagcPose, in order: nodes, global, local,
// local_quat_wxyz, positions, contact, root_velocity, translation). Little-endian.
using System;
using System.IO;
using System.Text;

namespace Aagc.Files
{
    /// <summary>Frames of six sensors, flat float arrays.</summary>
    public sealed class Sequence
    {
        public int Frames;
        public OrientationKind Kind;
        public bool HasTruth;
        /// <summary>[T][6][4 or 9].</summary>
        public float[] Orientation;
        /// <summary>[T][6][3], m/s².</summary>
        public float[] Acceleration;
        /// <summary>[T][15][9] true pelvis-relative node rotations (with truth).</summary>
        public float[] Nodes;
        /// <summary>[T][24][3] true positions, world axes, pelvis at the origin, m (with truth).</summary>
        public float[] Positions;

        public int Width { get { return Kind == OrientationKind.QuatWxyz ? 4 : 9; } }

        /// <summary>Frame t as the C struct.</summary>
        public AagcFrame Frame(int t)
        {
            return AagcFrame.From(Kind, Orientation, t * 6 * Width, Acceleration, t * 18);
        }
    }

    /// <summary>Reference poses.</summary>
    public sealed class Poses
    {
        public int Lookahead;
        public int Pushed;
        public int FromPush;
        /// <summary>[N][743]: nodes[135], global[216], local[216], local_quat_wxyz[96], positions[72],
        /// contact[2], root_velocity[3], translation[3].</summary>
        public float[][] Records;
    }

    public static class Reader
    {
        public const int PoseFloats = 135 + 216 + 216 + 96 + 72 + 2 + 3 + 3;

        private static float[] Floats(BinaryReader r, int n)
        {
            float[] v = new float[n];
            for (int i = 0; i < n; ++i)
            {
                v[i] = r.ReadSingle();
            }
            return v;
        }

        private static BinaryReader Open(string path, string magic, out long length)
        {
            return Open(File.ReadAllBytes(path), path, magic, out length);
        }

        private static BinaryReader Open(byte[] all, string path, string magic, out long length)
        {
            if (!BitConverter.IsLittleEndian)
            {
                throw new InvalidDataException("little-endian hosts only");
            }
            length = all.Length;
            if (all.Length < 24 || Encoding.ASCII.GetString(all, 0, 8) != magic)
            {
                throw new InvalidDataException(path + ": not a " + magic + " file");
            }
            BinaryReader r = new BinaryReader(new MemoryStream(all));
            r.ReadBytes(8);
            return r;
        }

        /// <summary>Reads a sequence file.</summary>
        public static Sequence ReadSequence(string path)
        {
            return ReadSequence(File.ReadAllBytes(path), path);
        }

        /// <summary>Reads a sequence file from its bytes (e.g. a Unity TextAsset's); `name`
        /// names it in errors.</summary>
        public static Sequence ReadSequence(byte[] bytes, string name)
        {
            string path = name;
            long length;
            using (BinaryReader r = Open(bytes, name, "AAGCSEQ1", out length))
            {
                Sequence s = new Sequence();
                s.Frames = (int)r.ReadUInt32();
                uint kind = r.ReadUInt32();
                if (kind > 1)
                {
                    throw new InvalidDataException(path + ": orientation kind " + kind);
                }
                s.Kind = (OrientationKind)kind;
                s.HasTruth = r.ReadUInt32() != 0;
                r.ReadUInt32();
                long want = 24 + 4L * s.Frames * (6 * s.Width + 18 + (s.HasTruth ? 135 + 72 : 0));
                if (length != want)
                {
                    throw new InvalidDataException(path + ": " + length + " bytes, expected " + want);
                }
                s.Orientation = Floats(r, s.Frames * 6 * s.Width);
                s.Acceleration = Floats(r, s.Frames * 18);
                if (s.HasTruth)
                {
                    s.Nodes = Floats(r, s.Frames * 135);
                    s.Positions = Floats(r, s.Frames * 72);
                }
                return s;
            }
        }

        /// <summary>Reads a pose file.</summary>
        public static Poses ReadPoses(string path)
        {
            long length;
            using (BinaryReader r = Open(path, "AAGCPOS2", out length))
            {
                Poses p = new Poses();
                int n = (int)r.ReadUInt32();
                p.Lookahead = (int)r.ReadUInt32();
                p.Pushed = (int)r.ReadUInt32();
                p.FromPush = (int)r.ReadUInt32();
                if (length != 24 + 4L * n * PoseFloats)
                {
                    throw new InvalidDataException(path + ": size does not match its header");
                }
                p.Records = new float[n][];
                for (int i = 0; i < n; ++i)
                {
                    p.Records[i] = Floats(r, PoseFloats);
                }
                return p;
            }
        }

        /// <summary>A pose's 743 floats in the record order.</summary>
        public static unsafe float[] Flatten(AagcPose p)
        {
            float[] v = new float[PoseFloats];
            int o = 0;
            for (int i = 0; i < 135; ++i) v[o++] = p.Nodes[i];
            for (int i = 0; i < 216; ++i) v[o++] = p.Global[i];
            for (int i = 0; i < 216; ++i) v[o++] = p.Local[i];
            for (int i = 0; i < 96; ++i) v[o++] = p.LocalQuatWxyz[i];
            for (int i = 0; i < 72; ++i) v[o++] = p.Positions[i];
            for (int i = 0; i < 2; ++i) v[o++] = p.Contact[i];
            for (int i = 0; i < 3; ++i) v[o++] = p.RootVelocity[i];
            for (int i = 0; i < 3; ++i) v[o++] = p.Translation[i];
            return v;
        }
    }
}
