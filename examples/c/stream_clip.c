/*
 * stream_clip.c: streams a prepared real clip through a libaagc session (plain C API) and
 * prints per-frame and mean pose error (Ang Err: mean geodesic angle over the 15 nodes,
 * degrees; Pos Err: mean position error over the 15 node joints, cm; the paper's
 * definitions, as examples/cpp, examples/python and examples/csharp compute them).
 *
 * Build and run from the repository root:
 *   cargo build --release -p aagc-cli -p aagc-ffi   # target/release/aagc, libaagc.so
 *   target/release/aagc prepare ../shared/data/mocap/cmu/131_01.bvh --out target/examples/prepared
 *   target/release/aagc infer --model models/aagc-medium.onnx --input target/examples/prepared \
 *       --stream-file target/examples/clip.bin     # CMU 131_01: virtual IMUs and ground truth
 *   gcc -std=c99 -O2 -Wall -Wextra -Werror -pedantic -I include examples/c/stream_clip.c -o target/release/stream_clip_c -L target/release -laagc -Wl,-rpath,"$PWD/target/release" -lm
 *   target/release/stream_clip_c [MODEL] [CLIP] [LOOKAHEAD]
 * Defaults: models/aagc-medium.onnx (the shipped model: about 11 degrees Ang Err, 5 cm Pos Err
 * on this clip of a subject it was not trained on), target/examples/clip.bin (any stream file
 * that `aagc infer --stream-file` writes from a prepared sequence, which holds the ground truth),
 * lookahead 5. The same with CMake: examples/cmake/CMakeLists.txt (find_package(aagc)).
 *
 * The clip is a "sequence file" (bindings/README.md): a 24-byte little-endian header (magic
 * AAGCSEQ1, u32 frames T, u32 orientation kind 0 = quaternion wxyz / 1 = matrix, u32 has-truth,
 * u32 reserved), then f32 orientation[T][6][4 or 9], f32 acceleration[T][6][3] and, with truth,
 * f32 nodes[T][15][9] and f32 positions[T][24][3].
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "aagc.h"

/* SMPL joint of each graph node (the order of AagcPose.nodes). */
static const int NODE_JOINTS[15] = {1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19};

typedef struct {
    uint32_t frames, kind, has_truth;
    float *orientation; /* [T][6][4 or 9] */
    float *acceleration; /* [T][6][3] */
    float *nodes;        /* [T][15][9] */
    float *positions;    /* [T][24][3] */
} Clip;

static uint32_t u32_le(const unsigned char *b) {
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
}

/* Reads `count` little-endian f32 into a new array (NULL on a short read). */
static float *read_f32(FILE *f, size_t count) {
    unsigned char *raw = malloc(count * 4);
    float *out = malloc(count * sizeof(float));
    size_t i;
    if (!raw || !out || fread(raw, 4, count, f) != count) {
        free(raw);
        free(out);
        return NULL;
    }
    for (i = 0; i < count; i++) {
        uint32_t bits = u32_le(raw + 4 * i);
        memcpy(&out[i], &bits, 4);
    }
    free(raw);
    return out;
}

/* Reads a sequence file; returns 0 on success, else prints why. */
static int read_clip(const char *path, Clip *c) {
    unsigned char h[24];
    size_t per;
    FILE *f = fopen(path, "rb");
    memset(c, 0, sizeof *c);
    if (!f) {
        fprintf(stderr, "error: cannot open %s (write one with `aagc infer --stream-file`: see the top of examples/c/stream_clip.c)\n", path);
        return 1;
    }
    if (fread(h, 1, 24, f) != 24 || memcmp(h, "AAGCSEQ1", 8) != 0) {
        fprintf(stderr, "error: %s is not a sequence file (magic AAGCSEQ1)\n", path);
        fclose(f);
        return 1;
    }
    c->frames = u32_le(h + 8);
    c->kind = u32_le(h + 12);
    c->has_truth = u32_le(h + 16);
    per = c->kind == AAGC_ORIENTATION_QUAT_WXYZ ? 4 : 9;
    c->orientation = read_f32(f, (size_t)c->frames * 6 * per);
    c->acceleration = read_f32(f, (size_t)c->frames * 6 * 3);
    if (c->has_truth) {
        c->nodes = read_f32(f, (size_t)c->frames * 15 * 9);
        c->positions = read_f32(f, (size_t)c->frames * 24 * 3);
    }
    fclose(f);
    if (!c->orientation || !c->acceleration || (c->has_truth && (!c->nodes || !c->positions))) {
        fprintf(stderr, "error: %s is truncated\n", path);
        return 1;
    }
    if (!c->has_truth) {
        fprintf(stderr, "error: %s has no ground truth\n", path);
        return 1;
    }
    return 0;
}

static void free_clip(Clip *c) {
    free(c->orientation);
    free(c->acceleration);
    free(c->nodes);
    free(c->positions);
}

/* Frame t of the clip as an AagcFrame. */
static AagcFrame clip_frame(const Clip *c, uint32_t t) {
    AagcFrame f;
    size_t per = c->kind == AAGC_ORIENTATION_QUAT_WXYZ ? 4 : 9;
    int k;
    memset(&f, 0, sizeof f);
    f.orientation_kind = c->kind;
    for (k = 0; k < 6; k++) {
        memcpy(f.orientation[k], &c->orientation[((size_t)t * 6 + k) * per], per * sizeof(float));
        memcpy(f.acceleration[k], &c->acceleration[((size_t)t * 6 + k) * 3], 3 * sizeof(float));
    }
    return f;
}

/* Geodesic angle between two row-major rotations, degrees. */
static double angle_deg(const float *a, const float *b) {
    double tr = 0.0, c;
    int i;
    for (i = 0; i < 9; i++) {
        tr += (double)a[i] * b[i];
    }
    c = (tr - 1.0) / 2.0;
    c = c < -1.0 ? -1.0 : (c > 1.0 ? 1.0 : c);
    return acos(c) * 180.0 / 3.14159265358979323846;
}

/* Prints and accumulates the errors of one pose. */
static void add_errors(const AagcPose *p, const Clip *c, double *sum_ang, double *sum_pos) {
    size_t t = (size_t)p->frame;
    double a = 0.0, d = 0.0;
    int n, i;
    for (n = 0; n < 15; n++) {
        int j = NODE_JOINTS[n];
        double s = 0.0;
        a += angle_deg(p->nodes[n], &c->nodes[(t * 15 + n) * 9]);
        for (i = 0; i < 3; i++) {
            double e = (double)p->positions[j][i] - c->positions[(t * 24 + j) * 3 + i];
            s += e * e;
        }
        d += sqrt(s);
    }
    a /= 15.0;
    d = 100.0 * d / 15.0;
    *sum_ang += a;
    *sum_pos += d;
    printf("frame %5lu  Ang Err %8.3f deg  Pos Err %8.3f cm\n", (unsigned long)t, a, d);
}

/* Prints the failing call's status and the thread's last error message. */
static int fail(const char *what, AagcStatus s) {
    char msg[1024];
    aagc_last_error(msg, sizeof msg);
    fprintf(stderr, "error: %s: %s: %s\n", what, aagc_status_name(s), msg);
    return 1;
}

int main(int argc, char **argv) {
    const char *model_path = argc > 1 ? argv[1] : "models/aagc-medium.onnx";
    const char *clip_path = argc > 2 ? argv[2] : "target/examples/clip.bin";
    uint32_t lookahead = argc > 3 ? (uint32_t)strtoul(argv[3], NULL, 10) : 5;
    AagcModel *model = NULL;
    AagcSession *session = NULL;
    AagcModelInfo info;
    AagcPose pose, *rest = NULL;
    AagcStatus s;
    Clip clip;
    double sum_ang = 0.0, sum_pos = 0.0, seconds = 0.0;
    size_t pending = 0, written = 0, count = 0, i;
    uint32_t frames = 0, t;
    int rc = 1;

    if (read_clip(clip_path, &clip) != 0) {
        free_clip(&clip);
        return 1;
    }
    if ((s = aagc_model_load(model_path, &model)) != AAGC_OK) {
        rc = fail("aagc_model_load", s);
        goto done;
    }
    if ((s = aagc_model_info(model, &info)) != AAGC_OK ||
        (s = aagc_session_new(model, lookahead, &session)) != AAGC_OK ||
        (s = aagc_session_latency(session, &frames, &seconds)) != AAGC_OK) {
        rc = fail("creating the session", s);
        goto done;
    }
    printf("model %s: hidden %u; clip %s: %u frames; lookahead %u (%.1f ms)\n", model_path,
           info.hidden, clip_path, clip.frames, frames, seconds * 1000.0);
    for (t = 0; t < clip.frames; t++) {
        AagcFrame f = clip_frame(&clip, t);
        uint8_t has = 0;
        if ((s = aagc_session_push(session, &f, &pose, &has)) != AAGC_OK) {
            rc = fail("aagc_session_push", s);
            goto done;
        }
        if (has) {
            add_errors(&pose, &clip, &sum_ang, &sum_pos);
            count++;
        }
    }
    if ((s = aagc_session_pending(session, &pending)) != AAGC_OK) {
        rc = fail("aagc_session_pending", s);
        goto done;
    }
    rest = malloc((pending ? pending : 1) * sizeof *rest);
    if ((s = aagc_session_flush(session, rest, pending, &written)) != AAGC_OK) {
        rc = fail("aagc_session_flush", s);
        goto done;
    }
    for (i = 0; i < written; i++) {
        add_errors(&rest[i], &clip, &sum_ang, &sum_pos);
        count++;
    }
    printf("mean over %lu frames: Ang Err %.3f deg, Pos Err %.3f cm\n", (unsigned long)count,
           sum_ang / (double)count, sum_pos / (double)count);
    rc = 0;
done:
    free(rest);
    aagc_session_free(session);
    aagc_model_free(model);
    free_clip(&clip);
    return rc;
}
