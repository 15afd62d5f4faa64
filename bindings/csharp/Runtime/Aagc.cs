// Aagc.cs: C# bindings of libaagc (P/Invoke over include/aagc.h). Unity-ready: drop this file
// (with AagcAvatar.cs and Aagc.asmdef) into Assets/Plugins/Aagc/ and the native library
// into the platform folders listed in bindings/csharp/README.md.
//
// Structs are blittable mirrors of the C structs ([StructLayout(LayoutKind.Sequential)],
// fixed-size float buffers), so frames and poses cross the boundary without marshalling
// copies; the file therefore needs unsafe code (mcs -unsafe; in Unity, Aagc.asmdef enables
// it). Handles are SafeHandles: Dispose() them, or the finalizer frees them.
//
// Frames and units (the C API's): SMPL world axes, right-handed: +Y up, +Z the subject's
// front, +X the subject's left; metres, m/s². Orientations sensor → world, quaternions wxyz,
// matrices row-major. Sensor order: left forearm, right forearm, left shank, right shank,
// head, pelvis. Unity's axes differ (left-handed); AagcAvatar.cs converts.
//
// Errors: every failing call throws AagcException with the status and the library's message
// (thread-local last error). Threads: one Model serves sessions on any threads; one Session
// per stream (calls on one session are serialised by the library).
using System;
using System.Runtime.InteropServices;
using System.Text;

namespace Aagc
{
    /// <summary>AagcStatus: explicit, never renumbered values.</summary>
    public enum Status : int
    {
        Ok = 0,
        NullArgument = 1,
        BadLength = 2,
        BadValue = 3,
        Io = 4,
        BadModel = 5,
        WrongState = 6,
        InvalidHandle = 7,
        Panic = 8,
        Internal = 9,
    }

    /// <summary>AagcFrame.OrientationKind.</summary>
    public enum OrientationKind : uint
    {
        /// <summary>Per sensor a unit quaternion w, x, y, z in the first 4 floats.</summary>
        QuatWxyz = 0,
        /// <summary>Per sensor a row-major 3×3 rotation matrix.</summary>
        Matrix = 1,
    }

    /// <summary>How a model stores its recurrent weights (AAGC_PRECISION_*): f32 as trained,
    /// or bf16 with f32 arithmetic (half the bytes; faster streaming of large models).</summary>
    public enum Precision : uint { F32 = 0, Bf16 = 1 }

    /// <summary>The pose held during calibration.</summary>
    public enum HeldPose : uint { TPose = 0, NPose = 1 }

    /// <summary>How a calibration finds its heading (AagcHeading.kind).</summary>
    public enum HeadingKind : uint { AlignedSensor = 0, Facing = 1, Known = 2, TPoseNPose = 3 }

    /// <summary>Frame of raw accelerations (AagcCalibrationOptions.acc_frame).</summary>
    public enum AccFrame : uint { Inertial = 0, Sensor = 1 }

    /// <summary>A failed libaagc call: its status and the library's message.</summary>
    public class AagcException : Exception
    {
        public Status Status { get; private set; }
        public string NativeMessage { get; private set; }

        public AagcException(Status status, string message)
            : base(status + ": " + message)
        {
            Status = status;
            NativeMessage = message;
        }
    }

    /// <summary>One frame of the six sensors (C AagcFrame; 292 bytes).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct AagcFrame
    {
        public uint OrientationKind;
        /// <summary>[6][9]: per sensor a quaternion wxyz (first 4) or a row-major 3×3.</summary>
        public fixed float Orientation[54];
        /// <summary>[6][3]: per sensor the acceleration, m/s².</summary>
        public fixed float Acceleration[18];

        /// <summary>From quaternions wxyz (24 floats) and accelerations (18 floats).</summary>
        public static AagcFrame FromQuaternions(float[] wxyz, float[] acc)
        {
            return From(Aagc.OrientationKind.QuatWxyz, wxyz, 0, acc, 0);
        }

        /// <summary>From row-major matrices (54 floats) and accelerations (18 floats).</summary>
        public static AagcFrame FromMatrices(float[] rows, float[] acc)
        {
            return From(Aagc.OrientationKind.Matrix, rows, 0, acc, 0);
        }

        /// <summary>From flat arrays at offsets: 24 (quaternion) or 54 (matrix) orientation
        /// floats at ori[oriOffset..], 18 acceleration floats at acc[accOffset..].</summary>
        public static AagcFrame From(OrientationKind kind, float[] ori, int oriOffset, float[] acc, int accOffset)
        {
            if (ori == null || acc == null)
            {
                throw new AagcException(Status.NullArgument, "orientation or acceleration is null");
            }
            int width = kind == Aagc.OrientationKind.QuatWxyz ? 4 : 9;
            if (oriOffset < 0 || ori.Length - oriOffset < 6 * width || accOffset < 0 || acc.Length - accOffset < 18)
            {
                throw new AagcException(Status.BadLength, string.Format(
                    "orientation needs {0} floats from offset {1} (has {2}), acceleration 18 from {3} (has {4})",
                    6 * width, oriOffset, ori.Length, accOffset, acc.Length));
            }
            AagcFrame f = new AagcFrame();
            f.OrientationKind = (uint)kind;
            for (int k = 0; k < 6; ++k)
            {
                for (int i = 0; i < width; ++i)
                {
                    f.Orientation[9 * k + i] = ori[oriOffset + width * k + i];
                }
            }
            for (int i = 0; i < 18; ++i)
            {
                f.Acceleration[i] = acc[accOffset + i];
            }
            return f;
        }
    }

    /// <summary>The pose of one frame (C AagcPose; 2984 bytes). Rotations row-major.</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct AagcPose
    {
        /// <summary>Frame index (0 = first frame pushed since creation or reset).</summary>
        public ulong Frame;
        /// <summary>[15][9] graph nodes' global rotations relative to the pelvis sensor.</summary>
        public fixed float Nodes[135];
        /// <summary>[24][9] world-frame global rotations of the SMPL joints.</summary>
        public fixed float Global[216];
        /// <summary>[24][9] SMPL local rotations (non-predicted joints identity).</summary>
        public fixed float Local[216];
        /// <summary>[24][4] the local rotations as quaternions wxyz, w ≥ 0.</summary>
        public fixed float LocalQuatWxyz[96];
        /// <summary>[24][3] joint positions, metres, world axes, pelvis at the origin (add
        /// Translation to place the body in the world).</summary>
        public fixed float Positions[72];
        /// <summary>1 when the model has a root-motion head and the fields below hold its
        /// outputs; 0 otherwise (they are zero, the root stays at the origin).</summary>
        public uint HasRoot;
        /// <summary>[2] probability that the left and right foot are planted.</summary>
        public fixed float Contact[2];
        /// <summary>[3] regressed root velocity, world axes, m/s.</summary>
        public fixed float RootVelocity[3];
        /// <summary>[3] the root (pelvis) position, world axes, metres, from the origin at the
        /// first frame since creation or reset.</summary>
        public fixed float Translation[3];
    }

    /// <summary>C AagcModelInfo.</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct ModelInfo
    {
        public uint Hidden;
        public uint Layers;
        public uint Nodes;
        /// <summary>1 bidirectional (any lookahead), 0 causal (lookahead 0).</summary>
        public uint Bidirectional;
        public double Fps;
        /// <summary>1 when the model has a root-motion head (poses carry Translation).</summary>
        public uint HasRoot;
        /// <summary>Always 0 (names the padding).</summary>
        public uint Reserved;
    }

    /// <summary>C AagcCalibrationOptions (fill defaults with CalibrationOptions.Defaults()).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct CalibrationOptions
    {
        /// <summary>Inertial up direction (default 0, 0, 1; NED 0, 0, -1; Y-up 0, 1, 0).</summary>
        public fixed double Up[3];
        /// <summary>m/s², removed when GravityIncluded (default 9.80665).</summary>
        public double Gravity;
        public double MaxSpreadDeg;
        public double MaxRestAcc;
        /// <summary>1: accelerations contain gravity (+g along up at rest); 0 (default): free.</summary>
        public uint GravityIncluded;
        /// <summary>AccFrame.Inertial (default) or AccFrame.Sensor.</summary>
        public uint AccFrame;
        /// <summary>1 (default): subtract each sensor's mean acceleration in the held pose.</summary>
        public uint AccOffset;
        public uint MinHeldFrames;

        /// <summary>The library's defaults.</summary>
        public static CalibrationOptions Defaults()
        {
            CalibrationOptions o = new CalibrationOptions();
            Native.Check(Native.aagc_calibration_default_options(ref o));
            return o;
        }
    }

    /// <summary>C AagcHeading.</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct Heading
    {
        public uint Kind;
        public uint Sensor;
        public fixed double Facing[3];
        public fixed double RMi[9];

        /// <summary>TransPose's method: sensor `sensor` held aligned with the SMPL axes.</summary>
        public static Heading AlignedSensor(uint sensor)
        {
            Heading h = new Heading();
            h.Kind = (uint)HeadingKind.AlignedSensor;
            h.Sensor = sensor;
            return h;
        }

        /// <summary>The heading from a held T-pose and N-pose.</summary>
        public static Heading TPoseNPose()
        {
            Heading h = new Heading();
            h.Kind = (uint)HeadingKind.TPoseNPose;
            return h;
        }
    }

    /// <summary>C AagcCalibrationParts (row-major rotations, m/s² offsets).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct CalibrationParts
    {
        public fixed double RMi[9];
        public fixed double RSb[54];
        public fixed double AccOffset[18];
    }

    /// <summary>The raw C functions. Prefer the classes below.</summary>
    public static class Native
    {
#if (UNITY_IOS || UNITY_WEBGL) && !UNITY_EDITOR
        public const string Lib = "__Internal";
#else
        /// <summary>libaagc.so (Linux, Android), aagc.dll (Windows), libaagc.dylib (macOS).</summary>
        public const string Lib = "aagc";
#endif

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern UIntPtr aagc_last_error(byte[] buf, UIntPtr len);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern void aagc_clear_last_error();
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern IntPtr aagc_status_name(int status);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern IntPtr aagc_version();

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_model_load(byte[] pathUtf8, out ModelHandle model);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_model_free(IntPtr model);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_model_load_bytes(byte[] bytes, UIntPtr len, out ModelHandle model);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_model_load_with_precision(byte[] pathUtf8, uint precision, out ModelHandle model);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_model_load_bytes_with_precision(byte[] bytes, UIntPtr len, uint precision, out ModelHandle model);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_model_info(ModelHandle model, out ModelInfo info);

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_model_run(ModelHandle model, [In] AagcFrame[] frames, UIntPtr count, CalibrationHandle calibration, [Out] AagcPose[] poses);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl, EntryPoint = "aagc_model_run")]
        public static extern Status aagc_model_run_uncalibrated(ModelHandle model, [In] AagcFrame[] frames, UIntPtr count, IntPtr nullCalibration, [Out] AagcPose[] poses);

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_new(ModelHandle model, uint lookahead, out SessionHandle session);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_free(IntPtr session);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_reset(SessionHandle session);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_set_threads(SessionHandle session, uint threads);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_latency(SessionHandle session, out uint frames, out double seconds);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_pending(SessionHandle session, out UIntPtr pending);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_push(SessionHandle session, ref AagcFrame frame, out AagcPose pose, out byte hasPose);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_sessions_push(IntPtr[] sessions, UIntPtr count, [In] AagcFrame[] frames, [Out] AagcPose[] poses, [Out] byte[] hasPose);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_flush(SessionHandle session, [Out] AagcPose[] poses, UIntPtr capacity, out UIntPtr written);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_push_at(SessionHandle session, double timestamp, ref AagcFrame frame, [Out] AagcPose[] poses, UIntPtr capacity, out UIntPtr written);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_push_at_capacity(SessionHandle session, out UIntPtr capacity);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_set_max_gap(SessionHandle session, double seconds);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_session_set_calibration(SessionHandle session, CalibrationHandle calibration);

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_default_options(ref CalibrationOptions options);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_new(ref CalibrationOptions options, out CalibrationHandle calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl, EntryPoint = "aagc_calibration_new")]
        public static extern Status aagc_calibration_new_default(IntPtr nullOptions, out CalibrationHandle calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_free(IntPtr calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_add_alignment_frame(CalibrationHandle calibration, ref AagcFrame raw);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_add_held_frame(CalibrationHandle calibration, uint heldPose, ref AagcFrame raw);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_finish(CalibrationHandle calibration, ref Heading heading);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_is_finished(CalibrationHandle calibration, out byte finished);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_parts(CalibrationHandle calibration, out CalibrationParts parts);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_from_parts(ref CalibrationOptions options, ref CalibrationParts parts, out CalibrationHandle calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern Status aagc_calibration_apply(CalibrationHandle calibration, ref AagcFrame raw, out AagcFrame calibrated);

        /// <summary>The calling thread's last error message ("" if none).</summary>
        public static string LastError()
        {
            int n = (int)aagc_last_error(null, UIntPtr.Zero);
            byte[] buf = new byte[n + 1];
            aagc_last_error(buf, (UIntPtr)buf.Length);
            return Encoding.UTF8.GetString(buf, 0, n);
        }

        /// <summary>Throws AagcException unless `s` is Ok.</summary>
        public static void Check(Status s)
        {
            if (s != Status.Ok)
            {
                throw new AagcException(s, LastError());
            }
        }

        /// <summary>The NUL-terminated UTF-8 bytes of a string.</summary>
        public static byte[] Utf8(string s)
        {
            byte[] b = Encoding.UTF8.GetBytes(s);
            byte[] z = new byte[b.Length + 1];
            Array.Copy(b, z, b.Length);
            return z;
        }
    }

    /// <summary>An owned model handle (aagc_model_free on release).</summary>
    public sealed class ModelHandle : SafeHandle
    {
        public ModelHandle() : base(IntPtr.Zero, true) { }
        public override bool IsInvalid { get { return handle == IntPtr.Zero; } }
        protected override bool ReleaseHandle() { return Native.aagc_model_free(handle) == Status.Ok; }
    }

    /// <summary>An owned session handle (aagc_session_free on release).</summary>
    public sealed class SessionHandle : SafeHandle
    {
        public SessionHandle() : base(IntPtr.Zero, true) { }
        public override bool IsInvalid { get { return handle == IntPtr.Zero; } }
        protected override bool ReleaseHandle() { return Native.aagc_session_free(handle) == Status.Ok; }
    }

    /// <summary>An owned calibration handle (aagc_calibration_free on release).</summary>
    public sealed class CalibrationHandle : SafeHandle
    {
        public CalibrationHandle() : base(IntPtr.Zero, true) { }
        public override bool IsInvalid { get { return handle == IntPtr.Zero; } }
        protected override bool ReleaseHandle() { return Native.aagc_calibration_free(handle) == Status.Ok; }
    }

    /// <summary>Library facts.</summary>
    public static class Library
    {
        /// <summary>The library's version string ("0.1.0").</summary>
        public static string Version { get { return Marshal.PtrToStringAnsi(Native.aagc_version()); } }

        /// <summary>The C name of a status ("AAGC_BAD_VALUE").</summary>
        public static string StatusName(Status s) { return Marshal.PtrToStringAnsi(Native.aagc_status_name((int)s)); }

        /// <summary>SMPL joint index of each of the 15 graph nodes (the order of AagcPose.Nodes).</summary>
        public static readonly int[] NodeJoints = { 1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19 };
    }

    /// <summary>The SMPL skeleton's tree and the SMPL → Unity axis conversion (used by
    /// AagcAvatar.cs; plain C# so that it is tested outside Unity).</summary>
    public static class Smpl
    {
        /// <summary>SMPL joint names, index = joint id.</summary>
        public static readonly string[] JointNames =
        {
            "Pelvis", "L_Hip", "R_Hip", "Spine1", "L_Knee", "R_Knee", "Spine2", "L_Ankle",
            "R_Ankle", "Spine3", "L_Foot", "R_Foot", "Neck", "L_Collar", "R_Collar", "Head",
            "L_Shoulder", "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist", "R_Wrist", "L_Hand", "R_Hand",
        };

        /// <summary>Parent of each SMPL joint (-1 for the pelvis); parents precede children.</summary>
        public static readonly int[] Parents =
            { -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21 };

        /// <summary>An SMPL rotation (quaternion wxyz; SMPL is right-handed, +X the subject's
        /// left, +Y up, +Z front) in Unity axes (left-handed, +X right, +Y up, +Z forward), in
        /// Unity's field order x, y, z, w. Vectors convert as (x, y, z) → (−x, y, z), the
        /// reflection S = diag(−1, 1, 1); rotations as S R S, which for a quaternion is
        /// (w, x, −y, −z).</summary>
        public static void ToUnityXyzw(float w, float x, float y, float z,
                                       out float ux, out float uy, out float uz, out float uw)
        {
            ux = x;
            uy = -y;
            uz = -z;
            uw = w;
        }
    }

    /// <summary>A loaded model file (aagc export, ONNX). Thread-safe; may be disposed while
    /// its sessions live (they keep what they need).</summary>
    public sealed class Model : IDisposable
    {
        private readonly ModelHandle handle;

        /// <summary>Loads `path`, its recurrent weights stored in `precision`. Throws
        /// AagcException (Io, BadModel, ...).</summary>
        public Model(string path, Precision precision = Precision.F32)
        {
            if (path == null)
            {
                throw new AagcException(Status.NullArgument, "path is null");
            }
            ModelHandle h;
            Status s = Native.aagc_model_load_with_precision(Native.Utf8(path), (uint)precision, out h);
            if (s != Status.Ok)
            {
                h.Dispose();
                Native.Check(s);
            }
            handle = h;
        }

        private Model(ModelHandle h) { handle = h; }

        /// <summary>A model from the bytes of an `aagc export` file held in memory: a Unity
        /// TextAsset's `bytes` (name the file `model.bytes`), a file read from an Android APK,
        /// a download. The bytes are read during the call only. Throws AagcException
        /// (BadModel naming `&lt;memory&gt;`, ...). `precision` as in the constructor.</summary>
        public static Model FromBytes(byte[] bytes, Precision precision = Precision.F32)
        {
            if (bytes == null)
            {
                throw new AagcException(Status.NullArgument, "bytes is null");
            }
            ModelHandle h;
            Status s = Native.aagc_model_load_bytes_with_precision(bytes, (UIntPtr)bytes.Length, (uint)precision, out h);
            if (s != Status.Ok)
            {
                h.Dispose();
                Native.Check(s);
            }
            return new Model(h);
        }

        public ModelHandle Handle { get { return handle; } }

        /// <summary>Runs a whole recording offline (aagc_model_run): one pose per frame, what a
        /// session whose lookahead covers the recording gives (within 1e-5); with a finished
        /// calibration the frames are raw readings. Throws AagcException naming a bad frame's
        /// index.</summary>
        public AagcPose[] Run(AagcFrame[] frames, Calibration calibration = null)
        {
            if (frames == null)
            {
                throw new AagcException(Status.NullArgument, "Run: frames is null");
            }
            AagcPose[] poses = new AagcPose[frames.Length];
            if (frames.Length == 0)
            {
                return poses;
            }
            UIntPtr n = (UIntPtr)frames.Length;
            Native.Check(calibration == null
                ? Native.aagc_model_run_uncalibrated(handle, frames, n, IntPtr.Zero, poses)
                : Native.aagc_model_run(handle, frames, n, calibration.Handle, poses));
            return poses;
        }

        /// <summary>Hidden size, layers, nodes, bidirectional, fps.</summary>
        public ModelInfo Info
        {
            get
            {
                ModelInfo i;
                Native.Check(Native.aagc_model_info(handle, out i));
                return i;
            }
        }

        public void Dispose() { handle.Dispose(); }
    }

    /// <summary>Calibration of raw sensors: alignment frames, held-pose frames, Finish().</summary>
    public sealed class Calibration : IDisposable
    {
        private readonly CalibrationHandle handle;

        /// <summary>With the library's default options.</summary>
        public Calibration()
        {
            CalibrationHandle h;
            Status s = Native.aagc_calibration_new_default(IntPtr.Zero, out h);
            handle = Take(s, h);
        }

        /// <summary>With `options` (start from CalibrationOptions.Defaults()).</summary>
        public Calibration(CalibrationOptions options)
        {
            CalibrationHandle h;
            Status s = Native.aagc_calibration_new(ref options, out h);
            handle = Take(s, h);
        }

        private Calibration(CalibrationHandle h) { handle = h; }

        /// <summary>A finished calibration from stored parts and the options it was made with.</summary>
        public static Calibration FromParts(CalibrationParts parts, CalibrationOptions options)
        {
            CalibrationHandle h;
            Status s = Native.aagc_calibration_from_parts(ref options, ref parts, out h);
            return new Calibration(Take(s, h));
        }

        private static CalibrationHandle Take(Status s, CalibrationHandle h)
        {
            if (s != Status.Ok)
            {
                h.Dispose();
                Native.Check(s);
            }
            return h;
        }

        public CalibrationHandle Handle { get { return handle; } }

        /// <summary>Adds one raw frame of the aligned-sensor recording.</summary>
        public void AddAlignmentFrame(AagcFrame raw) { Native.Check(Native.aagc_calibration_add_alignment_frame(handle, ref raw)); }

        /// <summary>Adds one raw frame of the subject holding `pose`.</summary>
        public void AddHeldFrame(AagcFrame raw, HeldPose pose) { Native.Check(Native.aagc_calibration_add_held_frame(handle, (uint)pose, ref raw)); }

        /// <summary>Computes the calibration with `heading`.</summary>
        public void Finish(Heading heading) { Native.Check(Native.aagc_calibration_finish(handle, ref heading)); }

        public bool IsFinished
        {
            get
            {
                byte f;
                Native.Check(Native.aagc_calibration_is_finished(handle, out f));
                return f != 0;
            }
        }

        /// <summary>The finished calibration's numbers (to store it).</summary>
        public CalibrationParts Parts
        {
            get
            {
                CalibrationParts p;
                Native.Check(Native.aagc_calibration_parts(handle, out p));
                return p;
            }
        }

        /// <summary>One raw frame to calibrated data (matrix kind, SMPL world frame).</summary>
        public AagcFrame Apply(AagcFrame raw)
        {
            AagcFrame c;
            Native.Check(Native.aagc_calibration_apply(handle, ref raw, out c));
            return c;
        }

        public void Dispose() { handle.Dispose(); }
    }

    /// <summary>One stream of frames through a model with a fixed lookahead (frames).</summary>
    public sealed class Session : IDisposable
    {
        private readonly SessionHandle handle;

        /// <summary>A session on `model` with `lookahead` frames (0 for causal models).</summary>
        public Session(Model model, uint lookahead)
        {
            if (model == null)
            {
                throw new AagcException(Status.NullArgument, "model is null");
            }
            SessionHandle h;
            Status s = Native.aagc_session_new(model.Handle, lookahead, out h);
            if (s != Status.Ok)
            {
                h.Dispose();
                Native.Check(s);
            }
            handle = h;
        }

        public SessionHandle Handle { get { return handle; } }

        /// <summary>Pushes one frame; true when `pose` was filled with the pose of frame
        /// pushed − 1 − lookahead. No allocation.</summary>
        public bool Push(ref AagcFrame frame, out AagcPose pose)
        {
            byte has;
            Native.Check(Native.aagc_session_push(handle, ref frame, out pose, out has));
            return has != 0;
        }

        /// <summary>Pushes one sample taken at `timestamp` seconds (increasing, any rate),
        /// resampled onto the model's 60 Hz grid (aagc_session_push_at: interpolation,
        /// repeated timestamps ignored, gaps up to SetMaxGap bridged, a longer gap restarts
        /// the stream after returning its pending poses). Returns the poses that became ready,
        /// in frame order. A session takes PushAt or Push, not both, until Reset().</summary>
        public AagcPose[] PushAt(double timestamp, ref AagcFrame frame)
        {
            UIntPtr cap;
            Native.Check(Native.aagc_session_push_at_capacity(handle, out cap));
            AagcPose[] buf = new AagcPose[(int)cap];
            UIntPtr written;
            Native.Check(Native.aagc_session_push_at(handle, timestamp, ref frame, buf, cap, out written));
            Array.Resize(ref buf, (int)written);
            return buf;
        }

        /// <summary>The longest gap between timestamped samples bridged by interpolation,
        /// seconds (default 0.25; 2/60 to 2).</summary>
        public void SetMaxGap(double seconds)
        {
            Native.Check(Native.aagc_session_set_max_gap(handle, seconds));
        }

        /// <summary>Ends the stream: the poses still pending, in frame order. Push needs
        /// Reset() afterwards.</summary>
        public AagcPose[] Flush()
        {
            int n = Pending;
            AagcPose[] buf = new AagcPose[n];
            UIntPtr written;
            Native.Check(Native.aagc_session_flush(handle, n == 0 ? null : buf, (UIntPtr)n, out written));
            if ((int)written != n)
            {
                Array.Resize(ref buf, (int)written);
            }
            return buf;
        }

        /// <summary>Frames pushed but not yet emitted.</summary>
        public int Pending
        {
            get
            {
                UIntPtr n;
                Native.Check(Native.aagc_session_pending(handle, out n));
                return (int)n;
            }
        }

        /// <summary>The lookahead in frames.</summary>
        public uint LatencyFrames
        {
            get
            {
                uint f;
                double s;
                Native.Check(Native.aagc_session_latency(handle, out f, out s));
                return f;
            }
        }

        /// <summary>The lookahead in seconds.</summary>
        public double LatencySeconds
        {
            get
            {
                uint f;
                double s;
                Native.Check(Native.aagc_session_latency(handle, out f, out s));
                return s;
            }
        }

        /// <summary>Forgets every frame and state (keeps the calibration).</summary>
        public void Reset() { Native.Check(Native.aagc_session_reset(handle)); }

        /// <summary>Lets the session's large products (paper size) use up to `threads` threads
        /// (1 to 16; 1 by default); poses are bitwise those of one thread.</summary>
        public void SetThreads(uint threads) { Native.Check(Native.aagc_session_set_threads(handle, threads)); }

        /// <summary>Attaches a copy of a finished calibration: Push then takes raw data.</summary>
        public void SetCalibration(Calibration c) { Native.Check(Native.aagc_session_set_calibration(handle, c.Handle)); }

        /// <summary>Pushes `frames[k]` into `sessions[k]` for every k in one call
        /// (aagc_sessions_push): sessions of one model, each once; their products run together
        /// and the poses are bitwise those of separate pushes. Fills `poses[k]` where the
        /// returned flag is true. On any error (an AagcException naming the session's index)
        /// no session changes.</summary>
        public static bool[] PushMany(Session[] sessions, AagcFrame[] frames, AagcPose[] poses)
        {
            if (sessions == null || frames == null || poses == null)
            {
                throw new AagcException(Status.NullArgument, "PushMany: sessions, frames and poses must not be null");
            }
            int n = sessions.Length;
            if (frames.Length != n || poses.Length < n)
            {
                throw new AagcException(Status.BadLength, string.Format(
                    "PushMany: {0} frames and {1} poses for {2} sessions", frames.Length, poses.Length, n));
            }
            IntPtr[] handles = new IntPtr[n];
            bool[] held = new bool[n];
            try
            {
                for (int k = 0; k < n; ++k)
                {
                    if (sessions[k] == null)
                    {
                        throw new AagcException(Status.NullArgument, "PushMany: sessions[" + k + "] is null");
                    }
                    sessions[k].handle.DangerousAddRef(ref held[k]);
                    handles[k] = sessions[k].handle.DangerousGetHandle();
                }
                byte[] has = new byte[n];
                Native.Check(Native.aagc_sessions_push(handles, (UIntPtr)n, frames, poses, has));
                bool[] filled = new bool[n];
                for (int k = 0; k < n; ++k)
                {
                    filled[k] = has[k] != 0;
                }
                return filled;
            }
            finally
            {
                for (int k = 0; k < n; ++k)
                {
                    if (held[k])
                    {
                        sessions[k].handle.DangerousRelease();
                    }
                }
            }
        }

        public void Dispose() { handle.Dispose(); }
    }
}
