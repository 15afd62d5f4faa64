// StreamPlayback.cs (sample of the libaagc package): plays a recorded stream of six sensors
// through an AagcAvatar on the same GameObject, in real time at 60 Hz, and loops.
//
// Set-up: a humanoid character in its T-pose with an Animator (no controller) and AagcAvatar
// (its modelAsset: the shipped models/aagc-medium.onnx renamed to .bytes); add this component
// and assign a stream file to `stream`: write one with
//   aagc infer --model models/aagc-medium.onnx --input RECORDING_OR_PREPARED --stream-file clip.bytes
// (a recording folder with ori.npy + acc.npy, or a prepared sequence), and drop it under
// Assets/. Press Play: the avatar moves as the recorded person did, 83 ms behind (lookahead 5).
//
// Compiled only inside Unity; tools/check compiles it with mono against the stand-ins in
// Tests~/UnityStandIns.cs.
#if UNITY_5_3_OR_NEWER
using System;
using UnityEngine;
using Aagc.Files;

namespace Aagc.Samples
{
    [DisallowMultipleComponent]
    public sealed class StreamPlayback : MonoBehaviour
    {
        [Tooltip("A stream file written by `aagc infer --stream-file`, renamed to .bytes")]
        public TextAsset stream;

        [Tooltip("Start again at the end of the stream")]
        public bool loop = true;

        private AagcAvatar avatar;
        private Sequence clip;
        private double clock;
        private int next;

        private void Start()
        {
            avatar = GetComponent<AagcAvatar>();
            if (avatar == null || stream == null)
            {
                Debug.LogError("StreamPlayback needs an AagcAvatar on the same GameObject and a stream file");
                enabled = false;
                return;
            }
            try
            {
                clip = Reader.ReadSequence(stream.bytes, stream.name);
            }
            catch (Exception e)
            {
                Debug.LogError("StreamPlayback: " + e.Message);
                enabled = false;
            }
        }

        private void Update()
        {
            if (avatar.Session == null)
            {
                return;
            }
            clock += Time.deltaTime;
            try
            {
                // Every frame whose time has come (frame k at k / 60 s).
                while (next < clip.Frames && next <= clock * 60.0)
                {
                    AagcFrame f = clip.Frame(next++);
                    avatar.PushFrame(ref f);
                }
            }
            catch (AagcException e)
            {
                Debug.LogError("StreamPlayback: frame " + (next - 1) + ": " + e.Message);
                enabled = false;
                return;
            }
            if (next >= clip.Frames && loop)
            {
                avatar.Session.Reset();
                next = 0;
                clock = 0.0;
            }
        }
    }
}
#endif
