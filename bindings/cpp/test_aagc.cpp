// The bindings scenario (CONVENTIONS.md item 13) through the C++ RAII header, against the
// Rust runtime's poses written by `cargo test -p aagc-tests --test bindings_scenario`
// (target/tmp/bindings-scenario/, layouts in bindings/README.md), plus bad input and threads.
//
// Build and run from the repository root (tools/check does exactly this):
//   cargo build -p aagc-ffi
//   g++ -std=c++17 -Wall -Wextra -Werror -pedantic -pthread -I include -I bindings/cpp bindings/cpp/test_aagc.cpp -o target/debug/test_aagc_cpp -L target/debug -laagc -Wl,-rpath,"$PWD/target/debug"
//   target/debug/test_aagc_cpp [SCENARIO_DIR]      # default target/tmp/bindings-scenario
// Exit status 0 when every check passes; prints one line per check.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <iterator>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "aagc.hpp"
#include "aagc_files.hpp"

namespace {

// The bindings vs the Rust runtime, max abs difference per float (issue 5).
constexpr double kScenarioAbsTol = 1e-5;
constexpr uint32_t kLookahead = 5;

int g_failures = 0;

void expect(bool ok, const std::string &what) {
    std::printf("%s %s\n", ok ? "ok  " : "FAIL", what.c_str());
    if (!ok) {
        ++g_failures;
    }
}

// Runs `f` and returns the status of the aagc::Error it throws (Ok if none); the message goes
// to `msg`.
aagc::Status status_of(const std::function<void()> &f, std::string *msg = nullptr) {
    try {
        f();
    } catch (const aagc::Error &e) {
        if (msg != nullptr) {
            *msg = e.message();
        }
        return e.status();
    }
    return aagc::Status::Ok;
}

// Expects `f` to throw aagc::Error with status `want` and a message (containing `needle`).
void expect_status(const std::function<void()> &f, aagc::Status want, const std::string &what,
                   const char *needle = nullptr) {
    std::string msg;
    const aagc::Status got = status_of(f, &msg);
    const bool ok = got == want && !msg.empty() && (needle == nullptr || msg.find(needle) != std::string::npos);
    expect(ok, what + ": " + aagc_status_name(static_cast<int32_t>(got)) + " (" + msg + ")");
}

double diff_floats(const float *a, const float *b, std::size_t n) {
    double worst = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
        worst = std::max(worst, std::fabs(static_cast<double>(a[i]) - b[i]));
    }
    return worst;
}

// Max abs difference over every field (quaternions up to sign), the root's included; -1 on a
// count or frame mismatch or a pose without its root (the scenario model has a root-motion
// head).
double max_diff(const std::vector<aagc::Pose> &got, const aagc::files::Poses &ref) {
    if (got.size() != ref.poses.size()) {
        return -1.0;
    }
    double worst = 0.0;
    for (std::size_t i = 0; i < got.size(); ++i) {
        const aagc::Pose &p = got[i];
        const aagc::Pose &r = ref.poses[i];
        if (p.frame != i || p.has_root != 1) {
            return -1.0;
        }
        worst = std::max(worst, diff_floats(p.contact, r.contact, 2));
        worst = std::max(worst, diff_floats(p.root_velocity, r.root_velocity, 3));
        worst = std::max(worst, diff_floats(p.translation, r.translation, 3));
        worst = std::max(worst, diff_floats(&p.nodes[0][0], &r.nodes[0][0], 15 * 9));
        worst = std::max(worst, diff_floats(&p.global[0][0], &r.global[0][0], 24 * 9));
        worst = std::max(worst, diff_floats(&p.local[0][0], &r.local[0][0], 24 * 9));
        worst = std::max(worst, diff_floats(&p.positions[0][0], &r.positions[0][0], 24 * 3));
        for (int j = 0; j < 24; ++j) {
            double plus = 0.0, minus = 0.0;
            for (int c = 0; c < 4; ++c) {
                plus = std::max(plus, std::fabs(static_cast<double>(p.local_quat_wxyz[j][c]) - r.local_quat_wxyz[j][c]));
                minus = std::max(minus, std::fabs(static_cast<double>(p.local_quat_wxyz[j][c]) + r.local_quat_wxyz[j][c]));
            }
            worst = std::max(worst, std::min(plus, minus));
        }
    }
    return worst;
}

struct Streamed {
    std::vector<aagc::Pose> poses;
    std::size_t from_push = 0;
    bool none_first = true; // the first `lookahead` pushes gave no pose
};

Streamed stream(aagc::Session &s, const aagc::files::Sequence &seq, uint32_t lookahead,
                const std::function<aagc::Frame(std::size_t)> &frame_at) {
    Streamed out;
    for (std::size_t t = 0; t < seq.frames; ++t) {
        std::optional<aagc::Pose> p = s.push(frame_at(t));
        if (p) {
            out.poses.push_back(*p);
        }
        if ((t < lookahead) == p.has_value()) {
            out.none_first = false;
        }
    }
    out.from_push = out.poses.size();
    for (const aagc::Pose &p : s.flush()) {
        out.poses.push_back(p);
    }
    return out;
}

Streamed stream(aagc::Session &s, const aagc::files::Sequence &seq, uint32_t lookahead) {
    return stream(s, seq, lookahead, [&](std::size_t t) { return seq.frame(t); });
}

// wxyz -> row-major 3x3 (float, normalised in double).
void quat_to_matrix(const float *q, float *m) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    const double n = std::sqrt(w * w + x * x + y * y + z * z);
    w /= n, x /= n, y /= n, z /= n;
    const double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                         2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                         2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
    for (int i = 0; i < 9; ++i) {
        m[i] = static_cast<float>(r[i]);
    }
}

bool file_exists(const std::string &p) { return std::ifstream(p).good(); }

} // namespace

int main(int argc, char **argv) {
    const std::string dir = argc > 1 ? argv[1] : "target/tmp/bindings-scenario";
    if (!file_exists(dir + "/model.onnx")) {
        std::fprintf(stderr, "%s/model.onnx not found: run `cargo test -p aagc-tests --test bindings_scenario`\n",
                     dir.c_str());
        return 2;
    }
    try {
        expect(aagc::version() == "0.1.0", "version " + aagc::version());
        expect(AAGC_VERSION_MAJOR == 0 && AAGC_VERSION_MINOR == 1 && AAGC_VERSION_PATCH == 0,
               "version macros 0.1.0");

        const aagc::Model model(dir + "/model.onnx");
        const aagc::ModelInfo info = model.info();
        expect(info.hidden == 64 && info.layers == 2 && info.nodes == 15 && info.bidirectional == 1 &&
                   info.fps == 60.0 && info.has_root == 1,
               "model info: hidden 64, 2 layers, 15 nodes, bidirectional, 60 fps, a root-motion head");

        const aagc::files::Sequence seq = aagc::files::read_sequence(dir + "/frames.bin");
        const aagc::files::Poses ref = aagc::files::read_poses(dir + "/expected.bin");

        // The scenario, quaternion input.
        aagc::Session s(model, kLookahead);
        const aagc::Latency lat = s.latency();
        expect(lat.frames == kLookahead && std::fabs(lat.seconds - kLookahead / 60.0) < 1e-12, "latency 5 frames");
        Streamed a = stream(s, seq, kLookahead);
        const double err = max_diff(a.poses, ref);
        std::printf("c++ scenario: %zu poses, max abs diff vs Rust %.2e\n", a.poses.size(), err);
        expect(err >= 0.0 && err < kScenarioAbsTol, "scenario (quaternions) equals Rust within 1e-5");
        expect(a.none_first && a.from_push == ref.from_push, "no pose for the first 5 pushes, then one per push");
        {
            const float *t = a.poses.back().translation;
            expect(std::sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]) > 0.05f, "the root moves (translation)");
        }

        // Push after flush: wrong state; reset starts a new stream, bit-identically.
        expect_status([&] { s.push(seq.frame(0)); }, aagc::Status::WrongState, "push after flush");
        s.reset();
        Streamed b = stream(s, seq, kLookahead);
        expect(max_diff(b.poses, aagc::files::Poses{0, 0, 0, a.poses}) == 0.0, "reset: same poses bit for bit");

        // Matrix input.
        {
            aagc::Session m(model, kLookahead);
            Streamed c = stream(m, seq, kLookahead, [&](std::size_t t) {
                float mats[6][9];
                for (int k = 0; k < 6; ++k) {
                    quat_to_matrix(&seq.ori[(t * 6 + k) * 4], mats[k]);
                }
                float acc[6][3];
                std::memcpy(acc, &seq.acc[t * 18], sizeof acc);
                return aagc::Frame::matrices(mats, acc);
            });
            expect(max_diff(c.poses, ref) >= 0.0 && max_diff(c.poses, ref) < kScenarioAbsTol,
                   "scenario (matrices) equals Rust within 1e-5");
        }

        // Calibration scenario.
        {
            const auto align = aagc::files::read_sequence(dir + "/calib_align.bin");
            const auto held = aagc::files::read_sequence(dir + "/calib_held.bin");
            const auto raw = aagc::files::read_sequence(dir + "/calib_raw.bin");
            const auto cref = aagc::files::read_poses(dir + "/expected_calibrated.bin");
            aagc::Calibration cal;
            aagc::Session cs(model, kLookahead);
            expect_status([&] { cs.set_calibration(cal); }, aagc::Status::WrongState, "unfinished calibration");
            for (std::size_t t = 0; t < align.frames; ++t) {
                cal.add_alignment_frame(align.frame(t));
            }
            for (std::size_t t = 0; t < held.frames; ++t) {
                cal.add_held_frame(held.frame(t), aagc::HeldPose::TPose);
            }
            expect(!cal.finished(), "not finished before finish()");
            cal.finish(aagc::Heading::aligned_sensor(0));
            cs.set_calibration(cal);
            Streamed c = stream(cs, raw, kLookahead);
            const double cerr = max_diff(c.poses, cref);
            std::printf("c++ calibrated scenario: max abs diff vs Rust %.2e\n", cerr);
            expect(cerr >= 0.0 && cerr < kScenarioAbsTol, "calibrated scenario equals Rust within 1e-5");
            // Restored from its parts: the same poses.
            aagc::Calibration restored = aagc::Calibration::from_parts(cal.parts());
            aagc::Session rs(model, kLookahead);
            rs.set_calibration(restored);
            const double rerr = max_diff(stream(rs, raw, kLookahead).poses, cref);
            expect(rerr >= 0.0 && rerr < kScenarioAbsTol, "calibration restored from its parts: same poses");
            // Bad options: zero up.
            aagc::CalibrationOptions o = aagc::CalibrationOptions::defaults();
            o.up[0] = o.up[1] = o.up[2] = 0.0;
            expect_status([&] { aagc::Calibration bad(o); }, aagc::Status::BadValue, "zero up", "options.up");
        }

        // Bad input: a status and a message, and the frame is not consumed.
        {
            aagc::Session bad(model, 0);
            aagc::Frame f = seq.frame(0);
            f.orientation[2][1] = std::nanf("");
            expect_status([&] { bad.push(f); }, aagc::Status::BadValue, "NaN quaternion", "sensor 2");
            f = seq.frame(0);
            for (int c = 0; c < 4; ++c) {
                f.orientation[3][c] *= 1.01f;
            }
            expect_status([&] { bad.push(f); }, aagc::Status::BadValue, "non-unit quaternion", "sensor 3");
            f = seq.frame(0);
            f.acceleration[5][0] = INFINITY;
            expect_status([&] { bad.push(f); }, aagc::Status::BadValue, "Inf acceleration", "sensor 5");
            f = seq.frame(0);
            f.orientation_kind = 7;
            expect_status([&] { bad.push(f); }, aagc::Status::BadValue, "unknown orientation kind", "orientation_kind");
            expect(bad.pending() == 0 && bad.push(seq.frame(0)).has_value(), "bad frames were not consumed");
        }
        expect_status([&] { aagc::Model m(dir + "/missing.onnx"); }, aagc::Status::Io, "missing model file", "missing.onnx");
        expect_status([&] { aagc::Model m(dir + "/frames.bin"); }, aagc::Status::BadModel, "not a model");
        {
            aagc::Session moved(model, 0);
            aagc::Session taken = std::move(moved);
            // The moved-from object holds no handle: the library reports the NULL.
            expect_status([&] { moved.reset(); }, aagc::Status::NullArgument, "moved-from session");
            taken.reset();
        }

        // A model from memory streams as the model from its file, byte for byte.
        {
            std::ifstream file(dir + "/model.onnx", std::ios::binary);
            std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
            expect(!bytes.empty(), "model.onnx read into memory");
            const aagc::Model mem = aagc::Model::from_bytes(bytes.data(), bytes.size());
            bytes.assign(bytes.size(), 0xAA);
            aagc::Session fs(model, kLookahead), ms(mem, kLookahead);
            const Streamed x = stream(fs, seq, kLookahead), y = stream(ms, seq, kLookahead);
            expect(max_diff(y.poses, aagc::files::Poses{0, 0, 0, x.poses}) == 0.0 && !y.poses.empty(),
                   "model from memory: the same poses as from its file");
            const unsigned char junk[16] = {7};
            expect_status([&] { aagc::Model::from_bytes(junk, sizeof junk); }, aagc::Status::BadModel,
                          "junk bytes", "<memory>");
            // bf16 weights: close to the f32 poses, not equal to them.
            const aagc::Model half(dir + "/model.onnx", AAGC_PRECISION_BF16);
            aagc::Session hs(half, kLookahead);
            const Streamed h = stream(hs, seq, kLookahead);
            const double d = max_diff(h.poses, aagc::files::Poses{0, 0, 0, x.poses});
            expect(h.poses.size() == x.poses.size() && d > 0.0 && d < 5e-2,
                   "bf16 weights: poses within 5e-2 of f32 (every entry) and not equal");
            expect_status([&] { aagc::Model(dir + "/model.onnx", 9); }, aagc::Status::BadValue,
                          "precision 9", "`precision` = 9");
        }

        // An offline run equals a session whose lookahead covers the stream.
        {
            std::vector<AagcFrame> frames;
            for (std::size_t i = 0; i < seq.frames; ++i) {
                frames.push_back(seq.frame(i));
            }
            const std::vector<aagc::Pose> offline = model.run(frames);
            aagc::Session full(model, static_cast<uint32_t>(seq.frames));
            const Streamed st = stream(full, seq, static_cast<uint32_t>(seq.frames));
            const double d = max_diff(offline, aagc::files::Poses{0, 0, 0, st.poses});
            expect(offline.size() == seq.frames && d >= 0.0 && d < kScenarioAbsTol,
                   "model.run equals a session covering the stream within 1e-5");
            frames[4].orientation[1][0] = std::nanf("");
            expect_status([&] { model.run(frames); }, aagc::Status::BadValue, "model.run with a bad frame", "frames[4]");
        }

        // Timestamped samples at 120 Hz (each frame on the 60 Hz grid and again between):
        // the grid frames are the samples themselves, so the poses equal untimed pushes byte
        // for byte; a sample from the past is refused.
        {
            aagc::Session us(model, kLookahead), ts(model, kLookahead);
            const Streamed want = stream(us, seq, kLookahead);
            std::vector<aagc::Pose> got;
            for (std::size_t i = 0; i < seq.frames; ++i) {
                const double t = 10.0 + static_cast<double>(i) / 60.0;
                for (const aagc::Pose &p : ts.push_at(t, seq.frame(i))) {
                    got.push_back(p);
                }
                if (i + 1 < seq.frames) {
                    for (const aagc::Pose &p : ts.push_at(t + 1.0 / 120.0, seq.frame(i))) {
                        got.push_back(p);
                    }
                }
            }
            for (const aagc::Pose &p : ts.flush()) {
                got.push_back(p);
            }
            expect(got.size() == want.poses.size() && !got.empty() &&
                       std::memcmp(got.data(), want.poses.data(), got.size() * sizeof(aagc::Pose)) == 0,
                   "120 Hz timestamped samples: the poses of untimed pushes byte for byte");
            aagc::Session bs(model, kLookahead);
            bs.push_at(1.0, seq.frame(0));
            expect_status([&] { bs.push_at(0.5, seq.frame(1)); }, aagc::Status::BadValue, "a sample from the past",
                          "before the previous sample");
            expect_status([&] { bs.push(seq.frame(1)); }, aagc::Status::WrongState, "untimed push on a timed session");
            expect_status([&] { bs.set_max_gap(0.0); }, aagc::Status::BadValue, "max gap 0", "max_gap");
        }

        // A batched push of three sessions (lookaheads 5, 0, 2; streams shifted) equals
        // separate pushes byte for byte; a bad frame names its index and changes nothing.
        {
            const uint32_t looks[3] = {kLookahead, 0, 2};
            const std::size_t shift[3] = {0, 3, 5};
            std::vector<aagc::Session> alone, together;
            for (uint32_t l : looks) {
                alone.emplace_back(model, l);
                together.emplace_back(model, l);
            }
            std::vector<aagc::Session *> ptrs;
            for (aagc::Session &t : together) {
                ptrs.push_back(&t);
            }
            bool same = true;
            std::size_t poses = 0;
            for (std::size_t t = 0; t < seq.frames; ++t) {
                std::vector<AagcFrame> frames;
                for (std::size_t k = 0; k < 3; ++k) {
                    frames.push_back(seq.frame((t + shift[k]) % seq.frames));
                }
                const std::vector<std::optional<aagc::Pose>> got = aagc::push_sessions(ptrs, frames);
                for (std::size_t k = 0; k < 3; ++k) {
                    const std::optional<aagc::Pose> want = alone[k].push(frames[k]);
                    same = same && want.has_value() == got[k].has_value() &&
                           (!want || std::memcmp(&*want, &*got[k], sizeof(aagc::Pose)) == 0);
                    poses += want.has_value() ? 1 : 0;
                }
            }
            expect(same && poses > 0, "batched push of 3 sessions equals separate pushes byte for byte");
            std::vector<AagcFrame> frames(3, seq.frame(0));
            frames[1].acceleration[2][0] = std::nanf("");
            expect_status([&] { aagc::push_sessions(ptrs, frames); }, aagc::Status::BadValue,
                          "batched push with a bad frame", "frames[1]");
            bool ends = true;
            for (std::size_t k = 0; k < 3; ++k) {
                const std::vector<aagc::Pose> a = alone[k].flush(), b = together[k].flush();
                ends = ends && a.size() == looks[k] && a.size() == b.size() &&
                       (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(aagc::Pose)) == 0);
            }
            expect(ends, "a refused batch changed no session (flushed ends equal)");
            expect(aagc::push_sessions({}, {}).empty(), "an empty batch");
        }

        // Many sessions on many threads, one model.
        {
            std::vector<double> errs(4, -1.0);
            std::vector<std::thread> ts;
            for (std::size_t i = 0; i < errs.size(); ++i) {
                ts.emplace_back([&, i] {
                    try {
                        aagc::Session ss(model, kLookahead);
                        errs[i] = max_diff(stream(ss, seq, kLookahead).poses, ref);
                    } catch (const std::exception &) {
                        errs[i] = -1.0;
                    }
                });
            }
            for (std::thread &t : ts) {
                t.join();
            }
            expect(std::all_of(errs.begin(), errs.end(), [](double e) { return e >= 0.0 && e < kScenarioAbsTol; }),
                   "4 sessions on 4 threads equal Rust within 1e-5");
        }
    } catch (const std::exception &e) {
        std::printf("FAIL unexpected exception: %s\n", e.what());
        ++g_failures;
    }
    std::printf("%s: %d failure(s)\n", g_failures == 0 ? "passed" : "FAILED", g_failures);
    return g_failures == 0 ? 0 : 1;
}
