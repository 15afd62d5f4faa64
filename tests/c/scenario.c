/*
 * The bindings scenario (bindings/README.md) from C: loads target/tmp/bindings-scenario/model.onnx,
 * streams frames.bin through a session with the lookahead recorded in expected.bin, flushes, and
 * compares every pose field with the Rust runtime's poses in expected.bin (max abs difference
 * below 1e-5; quaternions up to sign). Exit status 0 on agreement.
 *
 * Build and run from the repository root (tools/check does this after `cargo test`):
 *   cargo test -p aagc-tests --test bindings_scenario
 *   cargo build -p aagc-ffi
 *   gcc -std=c99 -Wall -Wextra -Werror -pedantic -I include tests/c/scenario.c \
 *       -L target/debug -laagc -Wl,-rpath,"$PWD/target/debug" -lm -o target/debug/scenario_c
 *   target/debug/scenario_c [SCENARIO_DIR]
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "aagc.h"

/* The bindings' shared tolerance: C vs the Rust runtime, per float. */
#define SCENARIO_ABS_TOL 1e-5
#define POSE_FLOATS 743

static unsigned char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    unsigned char *buf;
    long n;
    if (!f) {
        fprintf(stderr, "error: cannot open %s (run: cargo test -p aagc-tests --test bindings_scenario)\n", path);
        return NULL;
    }
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc((size_t)n);
    if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) {
        fprintf(stderr, "error: cannot read %s\n", path);
        fclose(f);
        free(buf);
        return NULL;
    }
    fclose(f);
    *len = (size_t)n;
    return buf;
}

static uint32_t u32_at(const unsigned char *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static float f32_at(const unsigned char *p) {
    uint32_t u = u32_at(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static void check(enum AagcStatus s, const char *what) {
    char msg[512];
    if (s != AAGC_OK) {
        aagc_last_error(msg, sizeof msg);
        fprintf(stderr, "error: %s: %s: %s\n", what, aagc_status_name(s), msg);
        exit(1);
    }
}

/* Max abs difference between a pose and an expected record (743 floats); a pose without its
 * root (has_root 0, the scenario model has a root-motion head) counts as a difference of 1e9. */
static double pose_diff(const AagcPose *p, const unsigned char *rec) {
    const float *fields[8];
    const size_t counts[8] = {15 * 9, 24 * 9, 24 * 9, 24 * 4, 24 * 3, 2, 3, 3};
    double worst = 0.0;
    size_t f, i, off = 0;
    fields[0] = &p->nodes[0][0];
    fields[1] = &p->global[0][0];
    fields[2] = &p->local[0][0];
    fields[3] = &p->local_quat_wxyz[0][0];
    fields[4] = &p->positions[0][0];
    fields[5] = &p->contact[0];
    fields[6] = &p->root_velocity[0];
    fields[7] = &p->translation[0];
    if (p->has_root != 1) {
        return 1e9;
    }
    for (f = 0; f < 8; f++) {
        for (i = 0; i < counts[f]; i++) {
            double want = f32_at(rec + 4 * (off + i));
            double got = fields[f][i];
            double d;
            if (f == 3) {
                /* quaternion sign: compare with the sign that makes w agree */
                size_t q = i / 4 * 4;
                double w_got = fields[f][q], w_want = f32_at(rec + 4 * (off + q));
                if (w_got * w_want < 0.0) {
                    got = -got;
                }
            }
            d = fabs(got - want);
            if (d > worst) {
                worst = d;
            }
        }
        off += counts[f];
    }
    return worst;
}

int main(int argc, char **argv) {
    const char *dir = argc > 1 ? argv[1] : "target/tmp/bindings-scenario";
    char path[1024];
    size_t flen, elen, i, written = 0, emitted = 0;
    unsigned char *frames, *expected;
    uint32_t t_frames, kind, n_poses, lookahead;
    size_t per;
    AagcModel *model = NULL;
    AagcSession *session = NULL;
    AagcPose *poses;
    double worst = 0.0;

    snprintf(path, sizeof path, "%s/frames.bin", dir);
    frames = read_file(path, &flen);
    snprintf(path, sizeof path, "%s/expected.bin", dir);
    expected = read_file(path, &elen);
    if (!frames || !expected || flen < 24 || elen < 24 || memcmp(frames, "AAGCSEQ1", 8) != 0 ||
        memcmp(expected, "AAGCPOS2", 8) != 0) {
        fprintf(stderr, "error: bad scenario files in %s\n", dir);
        return 1;
    }
    t_frames = u32_at(frames + 8);
    kind = u32_at(frames + 12);
    n_poses = u32_at(expected + 8);
    lookahead = u32_at(expected + 12);
    per = kind == 0 ? 4 : 9;
    if (flen < 24 + 4 * (size_t)t_frames * 6 * (per + 3) || elen != 24 + 4 * (size_t)n_poses * POSE_FLOATS ||
        n_poses != t_frames) {
        fprintf(stderr, "error: scenario file sizes do not match their headers\n");
        return 1;
    }
    snprintf(path, sizeof path, "%s/model.onnx", dir);
    check(aagc_model_load(path, &model), "aagc_model_load");
    check(aagc_session_new(model, lookahead, &session), "aagc_session_new");
    poses = calloc(t_frames, sizeof *poses);
    if (!poses) {
        return 1;
    }
    for (i = 0; i < t_frames; i++) {
        AagcFrame fr;
        uint8_t has = 0;
        size_t k, c;
        const unsigned char *ori = frames + 24 + 4 * i * 6 * per;
        const unsigned char *acc = frames + 24 + 4 * (size_t)t_frames * 6 * per + 4 * i * 6 * 3;
        memset(&fr, 0, sizeof fr);
        fr.orientation_kind = kind == 0 ? AAGC_ORIENTATION_QUAT_WXYZ : AAGC_ORIENTATION_MATRIX;
        for (k = 0; k < 6; k++) {
            for (c = 0; c < per; c++) {
                fr.orientation[k][c] = f32_at(ori + 4 * (k * per + c));
            }
            for (c = 0; c < 3; c++) {
                fr.acceleration[k][c] = f32_at(acc + 4 * (k * 3 + c));
            }
        }
        check(aagc_session_push(session, &fr, &poses[emitted], &has), "aagc_session_push");
        emitted += has;
    }
    check(aagc_session_flush(session, &poses[emitted], t_frames - emitted, &written), "aagc_session_flush");
    emitted += written;
    if (emitted != t_frames) {
        fprintf(stderr, "error: %zu poses for %u frames\n", emitted, (unsigned)t_frames);
        return 1;
    }
    for (i = 0; i < t_frames; i++) {
        double d = pose_diff(&poses[i], expected + 24 + 4 * i * POSE_FLOATS);
        if (poses[i].frame != i) {
            fprintf(stderr, "error: pose %zu has frame %llu\n", i, (unsigned long long)poses[i].frame);
            return 1;
        }
        if (d > worst) {
            worst = d;
        }
    }
    printf("c scenario: %u frames, lookahead %u, max |C - Rust| = %.3g (tolerance %g)\n",
           (unsigned)t_frames, (unsigned)lookahead, worst, SCENARIO_ABS_TOL);
    check(aagc_session_free(session), "aagc_session_free");
    check(aagc_model_free(model), "aagc_model_free");
    free(poses);
    free(frames);
    free(expected);
    return worst < SCENARIO_ABS_TOL ? 0 : 1;
}
