// AagcAvatar.cs: a Unity component that drives a humanoid's bones from a libaagc session.
// Compiled only inside Unity (UNITY_5_3_OR_NEWER); mono builds of the rest skip it, and
// tools/check compiles it against Tests~/UnityStandIns.cs (a compile check, no Unity behaviour).
//
// Use: add the package (bindings/csharp, package.json; see its README.md), the native library
// in the platform folders of bindings/csharp/README.md and the model either as a TextAsset
// (the .onnx file renamed to .bytes, assigned to modelAsset: loaded from memory, works in an
// Android APK) or under Assets/StreamingAssets/ (modelPath, default "aagc/model.onnx";
// desktop builds only, where StreamingAssets are plain files). Add this component to a
// character with a Humanoid Animator (no controller, or one that does not animate the
// driven bones), in its T-pose at start-up. Feed it 60 Hz sensor frames with PushFrame (from
// any thread); LateUpdate applies the newest pose.
//
// # SMPL -> Unity axes
// SMPL (the library's frame) is right-handed: +Y up, +Z the subject's front, +X the
// subject's LEFT. Unity is left-handed: +Y up, +Z forward, +X RIGHT. So a vector converts as
// (x, y, z)_unity = (-x, y, z)_smpl: the reflection S = diag(-1, 1, 1), which also turns
// right-handed into left-handed. A rotation R converts to S R S; for a quaternion wxyz this is
// (w, x, -y, -z), i.e. `new Quaternion(x, -y, -z, w)` in Unity's (x, y, z, w) order. S is a
// homomorphism (S A B S = (S A S)(S B S)), so local rotations compose along the SMPL tree
// exactly as in SMPL.
//
// # Rest pose
// An SMPL global rotation G_j maps joint j's rest (T-pose) frame to the world: G = identity in
// the T-pose, facing +Z. At Start the component records, for every mapped bone, its rotation
// relative to the character's root in the rig's T-pose, rest_j = root⁻¹ · bone_j. A pose then
// sets bone_j = root · S G_j S · rest_j, whatever the rig's own bone axes are. Bones are set
// as world rotations parent-first, so a rig without one of the spine bones still works
// (that SMPL joint is skipped, its children are placed in the world anyway).
//
// # Translation
// With a model that has a root-motion head (`aagc fit-root`; ModelInfo.HasRoot), each pose
// carries the root's position in the SMPL world (metres, from the origin at the session's
// first frame). With applyTranslation on (the default), LateUpdate moves translationTarget
// (default: this object) to its start position plus that translation in Unity axes, turned by
// the target's start rotation and scaled by translationScale (the rig's size against the SMPL
// body's; 1 for a human-sized rig): the avatar walks through the scene. Without a head, or with
// applyTranslation off, the object stays where it is and only the bones turn.
//
// # SMPL joints -> HumanBodyBones
// 0 Pelvis Hips, 1 L_Hip LeftUpperLeg, 2 R_Hip RightUpperLeg, 3 Spine1 Spine,
// 4 L_Knee LeftLowerLeg, 5 R_Knee RightLowerLeg, 6 Spine2 Chest, 7 L_Ankle LeftFoot,
// 8 R_Ankle RightFoot, 9 Spine3 UpperChest, 10 L_Foot LeftToes, 11 R_Foot RightToes,
// 12 Neck Neck, 13 L_Collar LeftShoulder, 14 R_Collar RightShoulder, 15 Head Head,
// 16 L_Shoulder LeftUpperArm, 17 R_Shoulder RightUpperArm, 18 L_Elbow LeftLowerArm,
// 19 R_Elbow RightLowerArm, 20 L_Wrist LeftHand, 21 R_Wrist RightHand; 22 L_Hand and
// 23 R_Hand (SMPL's finger base) are not mapped. The network predicts 15 of these joints; the
// others (ankles, feet, wrists, hands) keep their parent's rotation (identity local).
#if UNITY_5_3_OR_NEWER
using System;
using System.IO;
using UnityEngine;

namespace Aagc
{
    [DisallowMultipleComponent]
    public sealed class AagcAvatar : MonoBehaviour
    {
        [Tooltip("The humanoid Animator whose bones are driven (default: the one on this object).")]
        public Animator animator;

        [Tooltip("The model as a TextAsset (the .onnx file renamed to .bytes, anywhere under Assets/), " +
                 "loaded from memory: works in every build, an Android APK included. When set, modelPath is not used.")]
        public TextAsset modelAsset;

        [Tooltip("Model file: absolute, or relative to Application.streamingAssetsPath (desktop builds; " +
                 "inside an Android APK it cannot be opened by path: use modelAsset).")]
        public string modelPath = "aagc/model.onnx";

        [Tooltip("Lookahead in frames (latency lookahead / 60 s); 0 for causal models.")]
        public int lookahead = 5;

        [Tooltip("Move translationTarget by the model's root translation (models with a root-motion head).")]
        public bool applyTranslation = true;

        [Tooltip("The transform moved by the root translation (default: this object).")]
        public Transform translationTarget;

        [Tooltip("Metres of the rig per metre of the SMPL body (1 for a human-sized rig).")]
        public float translationScale = 1.0f;

        /// <summary>The HumanBodyBones driven by each SMPL joint (LastBone: not mapped).</summary>
        public static readonly HumanBodyBones[] SmplToUnity =
        {
            HumanBodyBones.Hips, HumanBodyBones.LeftUpperLeg, HumanBodyBones.RightUpperLeg,
            HumanBodyBones.Spine, HumanBodyBones.LeftLowerLeg, HumanBodyBones.RightLowerLeg,
            HumanBodyBones.Chest, HumanBodyBones.LeftFoot, HumanBodyBones.RightFoot,
#if UNITY_2017_1_OR_NEWER
            HumanBodyBones.UpperChest,
#else
            HumanBodyBones.LastBone,
#endif
            HumanBodyBones.LeftToes, HumanBodyBones.RightToes,
            HumanBodyBones.Neck, HumanBodyBones.LeftShoulder, HumanBodyBones.RightShoulder,
            HumanBodyBones.Head, HumanBodyBones.LeftUpperArm, HumanBodyBones.RightUpperArm,
            HumanBodyBones.LeftLowerArm, HumanBodyBones.RightLowerArm,
            HumanBodyBones.LeftHand, HumanBodyBones.RightHand,
            HumanBodyBones.LastBone, HumanBodyBones.LastBone,
        };

        private Model model;
        private Session session;
        private readonly Transform[] bones = new Transform[24];
        private readonly Quaternion[] rest = new Quaternion[24];
        private readonly Quaternion[] world = new Quaternion[24];
        private readonly object gate = new object();
        private AagcPose latest;
        private bool fresh;
        private Vector3 startPosition;
        private Quaternion startRotation;

        /// <summary>Whether the model has a root-motion head (poses carry a translation).</summary>
        public bool HasRoot { get; private set; }

        /// <summary>The newest applied root translation in Unity axes, metres (zero without a
        /// root-motion head).</summary>
        public Vector3 Translation { get; private set; }

        /// <summary>The session (for SetCalibration, Reset, latency).</summary>
        public Session Session { get { return session; } }

        /// <summary>Frame index of the newest pose applied, or -1.</summary>
        public long LastFrame { get; private set; }

        private void Start()
        {
            LastFrame = -1;
            if (animator == null)
            {
                animator = GetComponent<Animator>();
            }
            if (animator == null || !animator.isHuman)
            {
                Debug.LogError("AagcAvatar needs a humanoid Animator");
                enabled = false;
                return;
            }
            string path = Path.IsPathRooted(modelPath) ? modelPath : Path.Combine(Application.streamingAssetsPath, modelPath);
            if (modelAsset == null && path.Contains("://"))
            {
                Debug.LogError("AagcAvatar: the model path " + path + " is inside the build archive, which the " +
                               "library cannot open by path; rename the .onnx file to .bytes and assign it to modelAsset");
                enabled = false;
                return;
            }
            try
            {
                model = modelAsset != null ? Model.FromBytes(modelAsset.bytes) : new Model(path);
                session = new Session(model, (uint)Math.Max(0, lookahead));
                HasRoot = model.Info.HasRoot == 1;
            }
            catch (AagcException e)
            {
                Debug.LogError("AagcAvatar: " + e.Message);
                enabled = false;
                return;
            }
            if (translationTarget == null)
            {
                translationTarget = transform;
            }
            startPosition = translationTarget.position;
            startRotation = translationTarget.rotation;
            Quaternion rootInv = Quaternion.Inverse(transform.rotation);
            for (int j = 0; j < 24; ++j)
            {
                bones[j] = SmplToUnity[j] == HumanBodyBones.LastBone ? null : animator.GetBoneTransform(SmplToUnity[j]);
                rest[j] = bones[j] == null ? Quaternion.identity : rootInv * bones[j].rotation;
            }
        }

        /// <summary>Attaches a finished calibration (then PushFrame takes raw sensor data).
        /// Call before the first frame or after Session.Reset().</summary>
        public void SetCalibration(Calibration calibration)
        {
            session.SetCalibration(calibration);
        }

        /// <summary>Pushes one frame (any thread; 60 Hz). Returns false when the pose of an
        /// earlier frame is not due yet. Throws AagcException on bad input.</summary>
        public bool PushFrame(ref AagcFrame frame)
        {
            AagcPose pose;
            if (!session.Push(ref frame, out pose))
            {
                return false;
            }
            lock (gate)
            {
                latest = pose;
                fresh = true;
            }
            return true;
        }

        /// <summary>Pushes one sample taken at `timestamp` seconds, for sensors at another rate
        /// than 60 Hz or with jitter and dropped packets (Session.PushAt: resampled onto the
        /// 60 Hz grid). Returns how many poses became ready; the newest is applied. Throws
        /// AagcException on bad input or a timestamp that goes back.</summary>
        public int PushFrameAt(double timestamp, ref AagcFrame frame)
        {
            AagcPose[] poses = session.PushAt(timestamp, ref frame);
            if (poses.Length > 0)
            {
                lock (gate)
                {
                    latest = poses[poses.Length - 1];
                    fresh = true;
                }
            }
            return poses.Length;
        }

        /// <summary>PushFrame from flat arrays: 24 quaternion floats (wxyz per sensor) and 18
        /// acceleration floats (m/s²).</summary>
        public bool PushQuaternions(float[] wxyz, float[] acceleration)
        {
            AagcFrame f = AagcFrame.FromQuaternions(wxyz, acceleration);
            return PushFrame(ref f);
        }

        /// <summary>An SMPL wxyz quaternion as a Unity rotation (S R S, see the file comment).</summary>
        public static Quaternion SmplToUnityRotation(float w, float x, float y, float z)
        {
            float ux, uy, uz, uw;
            Smpl.ToUnityXyzw(w, x, y, z, out ux, out uy, out uz, out uw);
            return new Quaternion(ux, uy, uz, uw);
        }

        /// <summary>An SMPL vector (metres) in Unity axes.</summary>
        public static Vector3 SmplToUnityVector(float x, float y, float z)
        {
            return new Vector3(-x, y, z);
        }

        private unsafe void LateUpdate()
        {
            AagcPose pose;
            lock (gate)
            {
                if (!fresh)
                {
                    return;
                }
                pose = latest;
                fresh = false;
            }
            if (pose.HasRoot == 1)
            {
                Translation = SmplToUnityVector(pose.Translation[0], pose.Translation[1], pose.Translation[2]);
                if (applyTranslation && translationTarget != null)
                {
                    translationTarget.position = startPosition + startRotation * (Translation * translationScale);
                }
            }
            Quaternion root = transform.rotation;
            for (int j = 0; j < 24; ++j)
            {
                float* q = pose.LocalQuatWxyz + 4 * j;
                Quaternion local = SmplToUnityRotation(q[0], q[1], q[2], q[3]);
                world[j] = Smpl.Parents[j] < 0 ? local : world[Smpl.Parents[j]] * local;
                if (bones[j] != null)
                {
                    bones[j].rotation = root * world[j] * rest[j];
                }
            }
            LastFrame = (long)pose.Frame;
        }

        private void OnDestroy()
        {
            if (session != null)
            {
                session.Dispose();
            }
            if (model != null)
            {
                model.Dispose();
            }
        }
    }
}
#endif
