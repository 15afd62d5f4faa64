// UnityStandIns.cs: the few UnityEngine types Runtime/AagcAvatar.cs and the sample
// (Samples~/StreamPlayback) use, as empty stand-ins, so that mono can compile them outside Unity (`mcs -define:UNITY_5_3_OR_NEWER`, in
// tools/check). A compile check only: nothing here behaves like Unity.
using System;

namespace UnityEngine
{
    public class Object { public string name = ""; }
    public class Component : Object
    {
        public Transform transform = new Transform();
        public T GetComponent<T>() where T : class { return null; }
    }
    public class Behaviour : Component { public bool enabled = true; }
    public class MonoBehaviour : Behaviour { }
    public class Transform : Component { public Quaternion rotation; public Vector3 position; }
    public class Animator : Behaviour
    {
        public bool isHuman;
        public Transform GetBoneTransform(HumanBodyBones bone) { return null; }
    }
    public class TextAsset : Object { public byte[] bytes = new byte[0]; }
    public static class Application { public static string streamingAssetsPath = ""; }
    public static class Time { public static float deltaTime; }
    public static class Debug { public static void LogError(object message) { } }
    public struct Vector3
    {
        public float x, y, z;
        public Vector3(float x, float y, float z) { this.x = x; this.y = y; this.z = z; }
        public static Vector3 operator +(Vector3 a, Vector3 b) { return a; }
        public static Vector3 operator *(Vector3 a, float s) { return a; }
    }
    public struct Quaternion
    {
        public float x, y, z, w;
        public Quaternion(float x, float y, float z, float w) { this.x = x; this.y = y; this.z = z; this.w = w; }
        public static Quaternion identity { get { return new Quaternion(0, 0, 0, 1); } }
        public static Quaternion Inverse(Quaternion q) { return new Quaternion(-q.x, -q.y, -q.z, q.w); }
        public static Quaternion operator *(Quaternion a, Quaternion b) { return a; }
        public static Vector3 operator *(Quaternion a, Vector3 v) { return v; }
    }
    public enum HumanBodyBones
    {
        Hips, LeftUpperLeg, RightUpperLeg, LeftLowerLeg, RightLowerLeg, LeftFoot, RightFoot, Spine,
        Chest, Neck, Head, LeftShoulder, RightShoulder, LeftUpperArm, RightUpperArm, LeftLowerArm,
        RightLowerArm, LeftHand, RightHand, LeftToes, RightToes, UpperChest, LastBone,
    }
    [AttributeUsage(AttributeTargets.Field)]
    public sealed class TooltipAttribute : Attribute { public TooltipAttribute(string tooltip) { } }
    [AttributeUsage(AttributeTargets.Class)]
    public sealed class DisallowMultipleComponent : Attribute { }
}
