/*
 * abi_misuse.c: every misuse of the libaagc C API gets the right status and a message, never
 * a crash; many sessions on many threads give the same poses as one. Prints one line per
 * case and a closing "N passed, M failed" line; exits 1 on any mismatch.
 *
 * Build and run (from the repository root; tools/check does exactly this):
 *   cargo build -p aagc-ffi --locked
 *   mkdir -p target/tmp/abi
 *   cargo run -q -p aagc-cli -- export --preset small -o target/tmp/abi/small.onnx
 *   cargo run -q -p aagc-cli -- export --preset causal -o target/tmp/abi/causal.onnx
 *   gcc -std=c99 -Wall -Wextra -Werror -pedantic -pthread -Iinclude tests/c/abi_misuse.c \
 *       -Ltarget/debug -laagc -Wl,-rpath,"$PWD/target/debug" -lm -o target/tmp/abi/abi_misuse
 *   valgrind --error-exitcode=1 --leak-check=full --errors-for-leak-kinds=definite \
 *       target/tmp/abi/abi_misuse target/tmp/abi/small.onnx target/tmp/abi/causal.onnx
 *
 * argv[1]: a bidirectional model (`--preset small`); argv[2] (optional): a causal model.
 * Scratch files are written next to argv[1] (<argv[1]>.truncated, .garbage) and removed.
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "aagc.h"

static int passed = 0;
static int failed = 0;

/* The calling thread's last error ("" if none); `buf` must hold 512 bytes. */
static const char *last_error(char *buf) {
    size_t n = aagc_last_error(buf, 512);
    if (n == 0) {
        buf[0] = '\0';
    }
    return buf;
}

/* Records one case: `got` must equal `want`; a failure must have left a non-empty message
 * that names an aagc_ function, a success must have left none (the error was cleared just
 * before the call). */
static void check(const char *name, AagcStatus got, AagcStatus want) {
    char buf[512];
    const char *msg = last_error(buf);
    int ok = got == want;
    if (want != AAGC_OK) {
        ok = ok && strncmp(msg, "aagc_", 5) == 0;
    } else {
        ok = ok && msg[0] == '\0';
    }
    printf("%s %-58s %-20s %s\n", ok ? "ok  " : "FAIL", name, aagc_status_name(got), msg);
    if (!ok) {
        printf("     expected %s\n", aagc_status_name(want));
        failed++;
    } else {
        passed++;
    }
}

/* Records a plain condition. */
static void check_true(const char *name, int cond) {
    printf("%s %s\n", cond ? "ok  " : "FAIL", name);
    if (cond) {
        passed++;
    } else {
        failed++;
    }
}

#define EXPECT(name, call, want)          \
    do {                                  \
        aagc_clear_last_error();          \
        check((name), (call), (want));    \
    } while (0)

/* A unit quaternion wxyz of angle `a` about the unit axis (x, y, z). */
static void quat(float *q, double a, double x, double y, double z) {
    double n = sqrt(x * x + y * y + z * z);
    double s = sin(a / 2.0) / n;
    q[0] = (float)cos(a / 2.0);
    q[1] = (float)(s * x);
    q[2] = (float)(s * y);
    q[3] = (float)(s * z);
}

/* The rotation matrix (row-major) of the unit quaternion q (wxyz). */
static void quat_to_matrix(const float *q, float *m) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    m[0] = (float)(1 - 2 * (y * y + z * z));
    m[1] = (float)(2 * (x * y - w * z));
    m[2] = (float)(2 * (x * z + w * y));
    m[3] = (float)(2 * (x * y + w * z));
    m[4] = (float)(1 - 2 * (x * x + z * z));
    m[5] = (float)(2 * (y * z - w * x));
    m[6] = (float)(2 * (x * z - w * y));
    m[7] = (float)(2 * (y * z + w * x));
    m[8] = (float)(1 - 2 * (x * x + y * y));
}

/* Frame t of a smooth synthetic stream, as quaternions or matrices. */
static AagcFrame make_frame(int t, uint32_t kind) {
    AagcFrame f;
    int k;
    memset(&f, 0, sizeof f);
    f.orientation_kind = kind;
    for (k = 0; k < AAGC_NUM_SENSORS; k++) {
        float q[4];
        double s = t / 60.0;
        quat(q, 0.8 * sin(2.0 * s + k), 0.3 + 0.1 * k, 1.0, -0.2 * k);
        if (kind == AAGC_ORIENTATION_QUAT_WXYZ) {
            memcpy(f.orientation[k], q, sizeof q);
        } else {
            quat_to_matrix(q, f.orientation[k]);
        }
        f.acceleration[k][0] = (float)(2.0 * cos(3.0 * s + k));
        f.acceleration[k][1] = (float)(-1.0 * sin(2.0 * s));
        f.acceleration[k][2] = (float)(0.5 * k);
    }
    return f;
}

/* An identity frame (sensors at rest on perfectly mounted bones). */
static AagcFrame identity_frame(void) {
    AagcFrame f;
    int k;
    memset(&f, 0, sizeof f);
    f.orientation_kind = AAGC_ORIENTATION_MATRIX;
    for (k = 0; k < AAGC_NUM_SENSORS; k++) {
        f.orientation[k][0] = f.orientation[k][4] = f.orientation[k][8] = 1.0f;
    }
    return f;
}

/* Copies the first half of `src` to `dst`; 0 on success. */
static int write_truncated(const char *src, const char *dst) {
    FILE *in = fopen(src, "rb");
    FILE *out;
    long size;
    char *buf;
    size_t n;
    if (!in) {
        return -1;
    }
    fseek(in, 0, SEEK_END);
    size = ftell(in);
    fseek(in, 0, SEEK_SET);
    buf = malloc((size_t)size);
    n = fread(buf, 1, (size_t)size, in);
    fclose(in);
    out = fopen(dst, "wb");
    if (!out) {
        free(buf);
        return -1;
    }
    fwrite(buf, 1, n / 2, out);
    fclose(out);
    free(buf);
    return 0;
}

/* ---- many sessions on many threads ---- */

/* Each thread holds SESSIONS_PER_THREAD live sessions at once and pushes each frame to all
 * of them in turn (under valgrind every new thread costs seconds, a session almost nothing). */
#ifndef THREADS
#define THREADS 4
#endif
#define SESSIONS_PER_THREAD 4
#define THREAD_FRAMES 12
#define THREAD_LOOKAHEAD 2

typedef struct {
    const AagcModel *model;
    const AagcPose *want; /* THREAD_FRAMES reference poses */
    int mismatches;       /* poses that differ from `want` */
    int status_errors;    /* calls that did not return what they should */
} ThreadJob;

/* Bitwise equality of every field (not memcmp of the whole struct: its tail padding is
 * unspecified). */
static int same_pose(const AagcPose *a, const AagcPose *b) {
    return a->frame == b->frame && memcmp(a->nodes, b->nodes, sizeof a->nodes) == 0 &&
           memcmp(a->global, b->global, sizeof a->global) == 0 &&
           memcmp(a->local, b->local, sizeof a->local) == 0 &&
           memcmp(a->local_quat_wxyz, b->local_quat_wxyz, sizeof a->local_quat_wxyz) == 0 &&
           memcmp(a->positions, b->positions, sizeof a->positions) == 0;
}

/* Streams THREAD_FRAMES frames through `count` new sessions at once, frame by frame; writes
 * the poses of session i to out[i * THREAD_FRAMES ...]. Returns the number of calls that did
 * not succeed. */
static int stream_poses(const AagcModel *model, int count, AagcPose *out) {
    AagcSession *s[SESSIONS_PER_THREAD];
    int got[SESSIONS_PER_THREAD];
    int errors = 0, t, i;
    for (i = 0; i < count; i++) {
        s[i] = NULL;
        got[i] = 0;
        errors += aagc_session_new(model, THREAD_LOOKAHEAD, &s[i]) != AAGC_OK;
    }
    for (t = 0; t < THREAD_FRAMES; t++) {
        AagcFrame f = make_frame(t, t % 2 ? AAGC_ORIENTATION_QUAT_WXYZ : AAGC_ORIENTATION_MATRIX);
        for (i = 0; i < count; i++) {
            uint8_t has = 0;
            errors += aagc_session_push(s[i], &f, &out[i * THREAD_FRAMES + got[i]], &has) != AAGC_OK;
            got[i] += has;
        }
    }
    for (i = 0; i < count; i++) {
        size_t written = 0;
        errors += aagc_session_flush(s[i], &out[i * THREAD_FRAMES + got[i]],
                                     (size_t)(THREAD_FRAMES - got[i]), &written) != AAGC_OK;
        errors += got[i] + (int)written != THREAD_FRAMES;
        errors += aagc_session_free(s[i]) != AAGC_OK;
    }
    return errors;
}

static void *thread_main(void *arg) {
    ThreadJob *job = arg;
    AagcPose poses[SESSIONS_PER_THREAD * THREAD_FRAMES];
    AagcFrame bad = make_frame(0, AAGC_ORIENTATION_MATRIX);
    AagcSession *s = NULL;
    AagcPose pose;
    uint8_t has;
    char buf[512];
    int i;
    job->status_errors += stream_poses(job->model, SESSIONS_PER_THREAD, poses);
    for (i = 0; i < SESSIONS_PER_THREAD * THREAD_FRAMES; i++) {
        job->mismatches += !same_pose(&poses[i], &job->want[i % THREAD_FRAMES]);
    }
    /* Each thread's last error is its own. */
    aagc_clear_last_error();
    bad.acceleration[2][1] = NAN;
    job->status_errors += aagc_session_new(job->model, 0, &s) != AAGC_OK;
    job->status_errors += aagc_session_push(s, &bad, &pose, &has) != AAGC_BAD_VALUE;
    job->status_errors += strstr(last_error(buf), "sensor 2") == NULL;
    job->status_errors += aagc_session_free(s) != AAGC_OK;
    return NULL;
}

int main(int argc, char **argv) {
    char path[4096], buf[512];
    AagcModel *model = NULL, *causal = NULL, *m_out = NULL;
    AagcModelInfo info;
    AagcSession *s = NULL, *s2 = NULL, *s_out = NULL;
    AagcCalibration *cal = NULL, *c_out = NULL;
    AagcCalibrationOptions opts;
    AagcHeading heading;
    AagcCalibrationParts parts;
    AagcFrame good = make_frame(0, AAGC_ORIENTATION_QUAT_WXYZ), bad, raw, calibrated;
    AagcPose pose, poses[8];
    uint8_t has = 0, finished = 0;
    uint32_t frames = 0;
    double seconds = 0.0;
    size_t pending = 0, written = 0, n = 0;
    int local_variable = 0, i;
    char version[64];
    FILE *garbage;

    if (argc < 2) {
        fprintf(stderr, "usage: %s SMALL_MODEL.onnx [CAUSAL_MODEL.onnx]\n", argv[0]);
        return 2;
    }

    /* ---- version, status names, last error ---- */
    snprintf(version, sizeof version, "%d.%d.%d", AAGC_VERSION_MAJOR, AAGC_VERSION_MINOR,
             AAGC_VERSION_PATCH);
    check_true("aagc_version equals the header's version macros",
               strcmp(aagc_version(), version) == 0);
    check_true("aagc_status_name names the statuses",
               strcmp(aagc_status_name(AAGC_OK), "AAGC_OK") == 0 &&
                   strcmp(aagc_status_name(AAGC_INVALID_HANDLE), "AAGC_INVALID_HANDLE") == 0 &&
                   strcmp(aagc_status_name(AAGC_INTERNAL), "AAGC_INTERNAL") == 0);
    check_true("aagc_status_name of an unknown value",
               strcmp(aagc_status_name(-1), "AAGC_UNKNOWN_STATUS") == 0 &&
                   strcmp(aagc_status_name(10), "AAGC_UNKNOWN_STATUS") == 0);
    aagc_clear_last_error();
    check_true("no last error after aagc_clear_last_error", aagc_last_error(buf, sizeof buf) == 0);

    /* ---- loading ---- */
    m_out = (AagcModel *)&local_variable;
    EXPECT("model_load: NULL path", aagc_model_load(NULL, &m_out), AAGC_NULL_ARGUMENT);
    check_true("model_load: *out is NULL after a failure", m_out == NULL);
    EXPECT("model_load: NULL out", aagc_model_load(argv[1], NULL), AAGC_NULL_ARGUMENT);
    EXPECT("model_load: missing file", aagc_model_load("/nonexistent/aagc.onnx", &m_out), AAGC_IO);
    EXPECT("model_load: a directory", aagc_model_load("/", &m_out), AAGC_IO);
    snprintf(path, sizeof path, "%s.truncated", argv[1]);
    check_true("write a truncated copy of the model", write_truncated(argv[1], path) == 0);
    EXPECT("model_load: truncated file", aagc_model_load(path, &m_out), AAGC_BAD_MODEL);
    remove(path);
    snprintf(path, sizeof path, "%s.garbage", argv[1]);
    garbage = fopen(path, "wb");
    if (garbage) {
        fputs("this is not an ONNX model", garbage);
        fclose(garbage);
    }
    EXPECT("model_load: not a model", aagc_model_load(path, &m_out), AAGC_BAD_MODEL);
    remove(path);
    m_out = (AagcModel *)&local_variable;
    EXPECT("model_load_bytes: NULL bytes", aagc_model_load_bytes(NULL, 10, &m_out),
           AAGC_NULL_ARGUMENT);
    check_true("model_load_bytes: *out is NULL after a failure", m_out == NULL);
    EXPECT("model_load_bytes: no bytes", aagc_model_load_bytes(NULL, 0, &m_out), AAGC_BAD_MODEL);
    EXPECT("model_load_bytes: not a model",
           aagc_model_load_bytes((const uint8_t *)"not ONNX", 8, &m_out), AAGC_BAD_MODEL);
    EXPECT("model_load_bytes: NULL out",
           aagc_model_load_bytes((const uint8_t *)"not ONNX", 8, NULL), AAGC_NULL_ARGUMENT);
    m_out = (AagcModel *)&local_variable;
    EXPECT("model_load_with_precision: unknown precision",
           aagc_model_load_with_precision(argv[1], 2, &m_out), AAGC_BAD_VALUE);
    check_true("model_load_with_precision: *out is NULL after a failure", m_out == NULL);
    EXPECT("model_load_with_precision: NULL path",
           aagc_model_load_with_precision(NULL, AAGC_PRECISION_BF16, &m_out), AAGC_NULL_ARGUMENT);
    EXPECT("model_load_bytes_with_precision: unknown precision",
           aagc_model_load_bytes_with_precision((const uint8_t *)"not ONNX", 8, 3, &m_out),
           AAGC_BAD_VALUE);
    EXPECT("model_load_bytes_with_precision: NULL out",
           aagc_model_load_bytes_with_precision((const uint8_t *)"x", 1, AAGC_PRECISION_F32, NULL),
           AAGC_NULL_ARGUMENT);
    EXPECT("sessions_push: no sessions", aagc_sessions_push(NULL, 0, NULL, NULL, NULL), AAGC_OK);
    EXPECT("model_load: the model", aagc_model_load(argv[1], &model), AAGC_OK);
    if (model == NULL) {
        printf("%d passed, %d failed\n", passed, failed + 1);
        return 1;
    }
    EXPECT("model_info: NULL model", aagc_model_info(NULL, &info), AAGC_NULL_ARGUMENT);
    EXPECT("model_info: NULL out", aagc_model_info(model, NULL), AAGC_NULL_ARGUMENT);
    EXPECT("model_info: a foreign pointer",
           aagc_model_info((const AagcModel *)&local_variable, &info), AAGC_INVALID_HANDLE);
    EXPECT("model_info", aagc_model_info(model, &info), AAGC_OK);
    check_true("model_info: 15 nodes, 60 fps, bidirectional",
               info.nodes == 15 && info.fps == 60.0 && info.bidirectional == 1 && info.layers >= 1);

    /* ---- sessions ---- */
    s_out = (AagcSession *)&local_variable;
    EXPECT("session_new: NULL model", aagc_session_new(NULL, 0, &s_out), AAGC_NULL_ARGUMENT);
    check_true("session_new: *out is NULL after a failure", s_out == NULL);
    EXPECT("session_new: NULL out", aagc_session_new(model, 0, NULL), AAGC_NULL_ARGUMENT);
    EXPECT("session_new: a foreign pointer",
           aagc_session_new((const AagcModel *)&good, 0, &s_out), AAGC_INVALID_HANDLE);
    if (argc > 2) {
        EXPECT("model_load: the causal model", aagc_model_load(argv[2], &causal), AAGC_OK);
        EXPECT("session_new: lookahead 5 on a causal model", aagc_session_new(causal, 5, &s_out),
               AAGC_BAD_VALUE);
        EXPECT("model_free: the causal model", aagc_model_free(causal), AAGC_OK);
    }
    EXPECT("session_new: lookahead 2", aagc_session_new(model, 2, &s), AAGC_OK);
    EXPECT("model_info: a session handle", aagc_model_info((const AagcModel *)s, &info),
           AAGC_INVALID_HANDLE);
    EXPECT("session_reset: a model handle", aagc_session_reset((AagcSession *)model),
           AAGC_INVALID_HANDLE);
    EXPECT("session_latency: NULL frames", aagc_session_latency(s, NULL, &seconds),
           AAGC_NULL_ARGUMENT);
    EXPECT("session_latency: NULL seconds", aagc_session_latency(s, &frames, NULL),
           AAGC_NULL_ARGUMENT);
    EXPECT("session_latency", aagc_session_latency(s, &frames, &seconds), AAGC_OK);
    check_true("session_latency: 2 frames, 2/60 s", frames == 2 && fabs(seconds - 2.0 / 60.0) < 1e-12);
    EXPECT("session_pending: NULL out", aagc_session_pending(s, NULL), AAGC_NULL_ARGUMENT);

    /* ---- push: NULLs, NaN, Inf, non-unit quaternions, non-rotations ---- */
    EXPECT("push: NULL session", aagc_session_push(NULL, &good, &pose, &has), AAGC_NULL_ARGUMENT);
    EXPECT("push: NULL frame", aagc_session_push(s, NULL, &pose, &has), AAGC_NULL_ARGUMENT);
    EXPECT("push: NULL out", aagc_session_push(s, &good, NULL, &has), AAGC_NULL_ARGUMENT);
    EXPECT("push: NULL has_pose", aagc_session_push(s, &good, &pose, NULL), AAGC_NULL_ARGUMENT);
    EXPECT("push: a foreign session pointer",
           aagc_session_push((AagcSession *)&local_variable, &good, &pose, &has),
           AAGC_INVALID_HANDLE);
    bad = good;
    bad.acceleration[3][1] = NAN;
    EXPECT("push: NaN acceleration", aagc_session_push(s, &bad, &pose, &has), AAGC_BAD_VALUE);
    bad = good;
    bad.acceleration[0][2] = -INFINITY;
    EXPECT("push: -Inf acceleration", aagc_session_push(s, &bad, &pose, &has), AAGC_BAD_VALUE);
    bad = good;
    bad.orientation[5][0] = NAN;
    EXPECT("push: NaN quaternion", aagc_session_push(s, &bad, &pose, &has), AAGC_BAD_VALUE);
    bad = good;
    bad.orientation[2][1] = INFINITY;
    EXPECT("push: Inf quaternion", aagc_session_push(s, &bad, &pose, &has), AAGC_BAD_VALUE);
    bad = good;
    bad.orientation[4][0] *= 1.1f;
    EXPECT("push: quaternion of norm 1.09", aagc_session_push(s, &bad, &pose, &has),
           AAGC_BAD_VALUE);
    bad = good;
    memset(bad.orientation[1], 0, sizeof bad.orientation[1]);
    EXPECT("push: zero quaternion", aagc_session_push(s, &bad, &pose, &has), AAGC_BAD_VALUE);
    bad = make_frame(0, AAGC_ORIENTATION_MATRIX);
    bad.orientation[0][0] *= 2.0f;
    EXPECT("push: scaled matrix", aagc_session_push(s, &bad, &pose, &has), AAGC_BAD_VALUE);
    bad = identity_frame();
    bad.orientation[3][0] = -1.0f;
    EXPECT("push: reflection matrix (det -1)", aagc_session_push(s, &bad, &pose, &has),
           AAGC_BAD_VALUE);
    bad = make_frame(0, AAGC_ORIENTATION_MATRIX);
    bad.orientation[1][4] = INFINITY;
    EXPECT("push: Inf matrix entry", aagc_session_push(s, &bad, &pose, &has), AAGC_BAD_VALUE);
    bad = good;
    bad.orientation_kind = 7;
    EXPECT("push: unknown orientation_kind", aagc_session_push(s, &bad, &pose, &has),
           AAGC_BAD_VALUE);
    EXPECT("session_pending", aagc_session_pending(s, &pending), AAGC_OK);
    check_true("push: refused frames are not consumed (0 pending)", pending == 0);
    aagc_clear_last_error();
    bad = good;
    bad.acceleration[3][1] = NAN;
    aagc_session_push(s, &bad, &pose, &has);
    n = aagc_last_error(buf, sizeof buf);
    check_true("the message names the sensor", strstr(buf, "sensor 3 (right_shank)") != NULL);
    check_true("last_error: truncated copy, full length returned",
               aagc_last_error(buf, 8) == n && strlen(buf) == 7 && n > 7);
    check_true("last_error: NULL buffer returns the length", aagc_last_error(NULL, 100) == n);
    check_true("last_error: a successful call leaves it",
               aagc_session_pending(s, &pending) == AAGC_OK && aagc_last_error(NULL, 0) == n);

    /* ---- flush: lengths, order of calls ---- */
    for (i = 0; i < 4; i++) {
        AagcFrame f = make_frame(i, AAGC_ORIENTATION_MATRIX);
        EXPECT("push: a good frame", aagc_session_push(s, &f, &pose, &has), AAGC_OK);
        check_true(i < 2 ? "push: no pose yet (lookahead 2)" : "push: a pose, frame t - 2",
                   i < 2 ? has == 0 : (has == 1 && pose.frame == (uint64_t)(i - 2)));
    }
    EXPECT("flush: NULL written", aagc_session_flush(s, poses, 8, NULL), AAGC_NULL_ARGUMENT);
    EXPECT("flush: capacity 1 < 2 pending", aagc_session_flush(s, poses, 1, &written),
           AAGC_BAD_LENGTH);
    check_true("flush: *written is the count needed", written == 2);
    EXPECT("flush: NULL out with capacity 8", aagc_session_flush(s, NULL, 8, &written),
           AAGC_NULL_ARGUMENT);
    EXPECT("flush", aagc_session_flush(s, poses, 8, &written), AAGC_OK);
    check_true("flush: frames 2 and 3", written == 2 && poses[0].frame == 2 && poses[1].frame == 3);
    EXPECT("push after flush (no reset)", aagc_session_push(s, &good, &pose, &has),
           AAGC_WRONG_STATE);
    EXPECT("flush again: nothing, out may be NULL", aagc_session_flush(s, NULL, 0, &written),
           AAGC_OK);
    EXPECT("session_reset", aagc_session_reset(s), AAGC_OK);
    EXPECT("push after reset", aagc_session_push(s, &good, &pose, &has), AAGC_OK);

    /* ---- timestamped pushes: capacity, order of samples, mixing with untimed pushes ---- */
    {
        AagcPose timed[32];
        size_t cap = 0, got = 99;
        EXPECT("push_at_capacity: NULL out", aagc_session_push_at_capacity(s, NULL),
               AAGC_NULL_ARGUMENT);
        EXPECT("push_at_capacity", aagc_session_push_at_capacity(s, &cap), AAGC_OK);
        check_true("push_at_capacity: lookahead 2 + 1 + 15", cap == 18);
        EXPECT("push_at after an untimed push", aagc_session_push_at(s, 0.0, &good, timed, cap, &got),
               AAGC_WRONG_STATE);
        EXPECT("session_reset", aagc_session_reset(s), AAGC_OK);
        EXPECT("push_at: capacity 3", aagc_session_push_at(s, 0.0, &good, timed, 3, &got),
               AAGC_BAD_LENGTH);
        check_true("push_at: *written untouched on failure", got == 99);
        EXPECT("push_at: NULL out", aagc_session_push_at(s, 0.0, &good, NULL, cap, &got),
               AAGC_NULL_ARGUMENT);
        EXPECT("push_at: NULL written", aagc_session_push_at(s, 0.0, &good, timed, cap, NULL),
               AAGC_NULL_ARGUMENT);
        EXPECT("push_at: infinite timestamp",
               aagc_session_push_at(s, INFINITY, &good, timed, cap, &got), AAGC_BAD_VALUE);
        for (i = 0; i < 12; i++) {
            /* 120 Hz: every second sample completes a 60 Hz frame. */
            AagcFrame f = make_frame(i, AAGC_ORIENTATION_QUAT_WXYZ);
            EXPECT("push_at: a 120 Hz sample",
                   aagc_session_push_at(s, 3.0 + i / 120.0, &f, timed, cap, &got), AAGC_OK);
        }
        EXPECT("push_at: a sample from the past",
               aagc_session_push_at(s, 1.0, &good, timed, cap, &got), AAGC_BAD_VALUE);
        EXPECT("set_max_gap: NaN", aagc_session_set_max_gap(s, NAN), AAGC_BAD_VALUE);
        EXPECT("set_max_gap: 1 s", aagc_session_set_max_gap(s, 1.0), AAGC_OK);
        EXPECT("push_at: capacity now short",
               aagc_session_push_at(s, 4.0, &good, timed, cap, &got), AAGC_BAD_LENGTH);
        EXPECT("push_at_capacity", aagc_session_push_at_capacity(s, &cap), AAGC_OK);
        check_true("push_at_capacity: 2 + 1 + 60 with a 1 s gap", cap == 63);
        EXPECT("push: a timestamped session", aagc_session_push(s, &good, &pose, &has),
               AAGC_WRONG_STATE);
        EXPECT("session_reset", aagc_session_reset(s), AAGC_OK);
        EXPECT("push after reset", aagc_session_push(s, &good, &pose, &has), AAGC_OK);
    }

    /* ---- an offline run: poses per frame, NULLs, a bad frame ---- */
    {
        AagcFrame run_frames[6];
        AagcPose run_poses[6];
        for (i = 0; i < 6; i++) {
            run_frames[i] = make_frame(i, AAGC_ORIENTATION_QUAT_WXYZ);
        }
        EXPECT("model_run: 6 frames", aagc_model_run(model, run_frames, 6, NULL, run_poses), AAGC_OK);
        check_true("model_run: pose t is frame t", run_poses[0].frame == 0 && run_poses[5].frame == 5);
        EXPECT("model_run: no frames", aagc_model_run(model, NULL, 0, NULL, NULL), AAGC_OK);
        EXPECT("model_run: NULL frames", aagc_model_run(model, NULL, 6, NULL, run_poses), AAGC_NULL_ARGUMENT);
        EXPECT("model_run: NULL out", aagc_model_run(model, run_frames, 6, NULL, NULL), AAGC_NULL_ARGUMENT);
        EXPECT("model_run: NULL model", aagc_model_run(NULL, run_frames, 6, NULL, run_poses),
               AAGC_NULL_ARGUMENT);
        run_frames[3].acceleration[2][1] = NAN;
        EXPECT("model_run: a NaN in frame 3", aagc_model_run(model, run_frames, 6, NULL, run_poses),
               AAGC_BAD_VALUE);
        EXPECT("model_run: too many frames",
               aagc_model_run(model, run_frames, AAGC_MAX_RUN_FRAMES + 1, NULL, run_poses), AAGC_BAD_VALUE);
    }

    /* ---- calibration: options, order of calls ---- */
    EXPECT("calibration_default_options: NULL", aagc_calibration_default_options(NULL),
           AAGC_NULL_ARGUMENT);
    EXPECT("calibration_default_options", aagc_calibration_default_options(&opts), AAGC_OK);
    opts.up[0] = opts.up[1] = opts.up[2] = 0.0;
    c_out = (AagcCalibration *)&local_variable;
    EXPECT("calibration_new: zero up axis", aagc_calibration_new(&opts, &c_out), AAGC_BAD_VALUE);
    check_true("calibration_new: *out is NULL after a failure", c_out == NULL);
    aagc_calibration_default_options(&opts);
    opts.gravity_included = 2;
    EXPECT("calibration_new: flag 2", aagc_calibration_new(&opts, &c_out), AAGC_BAD_VALUE);
    aagc_calibration_default_options(&opts);
    opts.gravity = NAN;
    EXPECT("calibration_new: NaN gravity", aagc_calibration_new(&opts, &c_out), AAGC_BAD_VALUE);
    EXPECT("calibration_new: NULL out", aagc_calibration_new(NULL, NULL), AAGC_NULL_ARGUMENT);
    EXPECT("calibration_new: defaults (NULL options)", aagc_calibration_new(NULL, &cal), AAGC_OK);
    memset(&heading, 0, sizeof heading);
    heading.kind = AAGC_HEADING_KNOWN;
    heading.r_mi[0] = heading.r_mi[4] = heading.r_mi[8] = 1.0;
    EXPECT("session_set_calibration before finish", aagc_session_set_calibration(s, cal),
           AAGC_WRONG_STATE);
    raw = identity_frame();
    EXPECT("calibration_apply before finish", aagc_calibration_apply(cal, &raw, &calibrated),
           AAGC_WRONG_STATE);
    EXPECT("calibration_parts before finish", aagc_calibration_parts(cal, &parts),
           AAGC_WRONG_STATE);
    EXPECT("calibration_finish without frames", aagc_calibration_finish(cal, &heading),
           AAGC_WRONG_STATE);
    EXPECT("calibration_finish: NULL heading", aagc_calibration_finish(cal, NULL),
           AAGC_NULL_ARGUMENT);
    heading.kind = 9;
    EXPECT("calibration_finish: unknown heading kind", aagc_calibration_finish(cal, &heading),
           AAGC_BAD_VALUE);
    heading.kind = AAGC_HEADING_ALIGNED_SENSOR;
    EXPECT("calibration_finish: aligned sensor without alignment frames",
           aagc_calibration_finish(cal, &heading), AAGC_WRONG_STATE);
    heading.kind = AAGC_HEADING_KNOWN;
    EXPECT("calibration_add_held_frame: held_pose 5",
           aagc_calibration_add_held_frame(cal, 5, &raw), AAGC_BAD_VALUE);
    EXPECT("calibration_add_held_frame: NULL frame",
           aagc_calibration_add_held_frame(cal, AAGC_TPOSE, NULL), AAGC_NULL_ARGUMENT);
    bad = raw;
    bad.orientation[0][0] = NAN;
    EXPECT("calibration_add_held_frame: NaN", aagc_calibration_add_held_frame(cal, AAGC_TPOSE, &bad),
           AAGC_BAD_VALUE);
    EXPECT("calibration_add_alignment_frame: a session handle",
           aagc_calibration_add_alignment_frame((AagcCalibration *)s, &raw), AAGC_INVALID_HANDLE);
    for (i = 0; i < 10; i++) {
        aagc_calibration_add_held_frame(cal, AAGC_TPOSE, &raw);
    }
    EXPECT("calibration_finish: 10 < 30 held frames", aagc_calibration_finish(cal, &heading),
           AAGC_BAD_VALUE);
    for (i = 0; i < 30; i++) {
        aagc_calibration_add_held_frame(cal, AAGC_TPOSE, &raw);
    }
    heading.r_mi[0] = 2.0;
    EXPECT("calibration_finish: r_mi not a rotation", aagc_calibration_finish(cal, &heading),
           AAGC_BAD_VALUE);
    heading.r_mi[0] = 1.0;
    EXPECT("calibration_is_finished: NULL out", aagc_calibration_is_finished(cal, NULL),
           AAGC_NULL_ARGUMENT);
    EXPECT("calibration_finish", aagc_calibration_finish(cal, &heading), AAGC_OK);
    aagc_calibration_is_finished(cal, &finished);
    check_true("calibration_is_finished", finished == 1);
    EXPECT("calibration_finish twice", aagc_calibration_finish(cal, &heading), AAGC_WRONG_STATE);
    EXPECT("calibration_add_held_frame after finish",
           aagc_calibration_add_held_frame(cal, AAGC_TPOSE, &raw), AAGC_WRONG_STATE);
    EXPECT("calibration_parts", aagc_calibration_parts(cal, &parts), AAGC_OK);
    check_true("calibration_parts: identity heading and offsets",
               parts.r_mi[0] == 1.0 && parts.r_sb[3][4] == 1.0 && parts.acc_offset[2][1] == 0.0);
    EXPECT("calibration_apply: NULL out", aagc_calibration_apply(cal, &raw, NULL),
           AAGC_NULL_ARGUMENT);
    EXPECT("calibration_apply", aagc_calibration_apply(cal, &good, &calibrated), AAGC_OK);
    EXPECT("session_set_calibration mid-stream", aagc_session_set_calibration(s, cal),
           AAGC_WRONG_STATE);
    EXPECT("session_set_calibration: NULL calibration", aagc_session_set_calibration(s, NULL),
           AAGC_NULL_ARGUMENT);
    aagc_session_reset(s);
    EXPECT("session_set_calibration after reset", aagc_session_set_calibration(s, cal), AAGC_OK);
    EXPECT("calibration_free", aagc_calibration_free(cal), AAGC_OK);
    EXPECT("push through the session's copy of the calibration",
           aagc_session_push(s, &good, &pose, &has), AAGC_OK);
    EXPECT("calibration_apply after free", aagc_calibration_apply(cal, &raw, &calibrated),
           AAGC_INVALID_HANDLE);
    EXPECT("calibration_free twice", aagc_calibration_free(cal), AAGC_INVALID_HANDLE);
    parts.r_sb[1][0] = NAN;
    EXPECT("calibration_from_parts: NaN", aagc_calibration_from_parts(NULL, &parts, &c_out),
           AAGC_BAD_VALUE);
    EXPECT("calibration_from_parts: NULL parts", aagc_calibration_from_parts(NULL, NULL, &c_out),
           AAGC_NULL_ARGUMENT);

    /* ---- many sessions on many threads ---- */
    {
        AagcPose want[THREAD_FRAMES];
        ThreadJob jobs[THREADS];
        pthread_t threads[THREADS];
        int t, mismatches = 0, status_errors = 0, started = 0;
        check_true("one session streams the reference poses", stream_poses(model, 1, want) == 0);
        for (t = 0; t < THREADS; t++) {
            jobs[t].model = model;
            jobs[t].want = want;
            jobs[t].mismatches = 0;
            jobs[t].status_errors = 0;
            started += pthread_create(&threads[t], NULL, thread_main, &jobs[t]) == 0;
        }
        check_true("pthread_create", started == THREADS);
        for (t = 0; t < started; t++) {
            pthread_join(threads[t], NULL);
            mismatches += jobs[t].mismatches;
            status_errors += jobs[t].status_errors;
        }
        check_true("4 threads x 4 live sessions: every pose equals the reference",
                   mismatches == 0);
        check_true("4 threads: every status as expected, thread-local messages",
                   status_errors == 0);
    }

    /* ---- use after free ---- */
    EXPECT("session_new: a second session", aagc_session_new(model, 0, &s2), AAGC_OK);
    EXPECT("model_free", aagc_model_free(model), AAGC_OK);
    EXPECT("model_info after free", aagc_model_info(model, &info), AAGC_INVALID_HANDLE);
    EXPECT("session_new on a freed model", aagc_session_new(model, 0, &s_out),
           AAGC_INVALID_HANDLE);
    EXPECT("model_free twice", aagc_model_free(model), AAGC_INVALID_HANDLE);
    EXPECT("push after the model was freed (the session keeps it)",
           aagc_session_push(s2, &good, &pose, &has), AAGC_OK);
    EXPECT("session_free", aagc_session_free(s), AAGC_OK);
    EXPECT("push after session_free", aagc_session_push(s, &good, &pose, &has),
           AAGC_INVALID_HANDLE);
    EXPECT("session_reset after free", aagc_session_reset(s), AAGC_INVALID_HANDLE);
    EXPECT("session_free twice", aagc_session_free(s), AAGC_INVALID_HANDLE);
    EXPECT("session_free: the second session", aagc_session_free(s2), AAGC_OK);
    EXPECT("model_free(NULL)", aagc_model_free(NULL), AAGC_OK);
    EXPECT("session_free(NULL)", aagc_session_free(NULL), AAGC_OK);
    EXPECT("calibration_free(NULL)", aagc_calibration_free(NULL), AAGC_OK);

    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
