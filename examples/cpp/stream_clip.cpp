// stream_clip.cpp: streams a prepared real clip through a libaagc session (C++ RAII header)
// and prints per-frame and mean pose error (Ang Err: mean angle over the 15 nodes, degrees;
// Pos Err: mean position error over the 15 node joints, cm; the paper's definitions).
//
// Build and run from the repository root:
//   cargo build --release -p aagc-cli -p aagc-ffi   # target/release/aagc, libaagc.so
//   target/release/aagc prepare ../shared/data/mocap/cmu/131_01.bvh --out target/examples/prepared
//   target/release/aagc infer --model models/aagc-medium.onnx --input target/examples/prepared --stream-file target/examples/clip.bin
//                                                    # CMU 131_01: virtual IMUs and ground truth
//   g++ -std=c++17 -O2 -Wall -Wextra -Werror -pedantic -I include -I bindings/cpp examples/cpp/stream_clip.cpp -o target/release/stream_clip_cpp -L target/release -laagc -Wl,-rpath,"$PWD/target/release"
//   target/release/stream_clip_cpp [MODEL] [CLIP] [LOOKAHEAD]
// Defaults: models/aagc-medium.onnx (the shipped model: about 11 degrees Ang Err, 5 cm Pos Err
// on this clip of a subject it was not trained on), target/examples/clip.bin (any stream file
// that `aagc infer --stream-file` writes from a prepared sequence, which holds the ground truth),
// lookahead 5. The same with CMake: examples/cmake/CMakeLists.txt (find_package(aagc)).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "aagc.hpp"
#include "aagc_files.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;

// SMPL joint of each graph node (the order of AagcPose::nodes).
constexpr int kNodeJoints[15] = {1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19};

// Geodesic angle between two row-major rotations, degrees.
double angle_deg(const float *a, const float *b) {
    double tr = 0.0;
    for (int i = 0; i < 9; ++i) {
        tr += static_cast<double>(a[i]) * b[i];
    }
    const double c = std::max(-1.0, std::min(1.0, (tr - 1.0) / 2.0));
    return std::acos(c) * 180.0 / kPi;
}

struct Errors {
    std::vector<double> ang, pos;

    void add(const aagc::Pose &p, const aagc::files::Sequence &clip) {
        const std::size_t t = p.frame;
        double a = 0.0, d = 0.0;
        for (int n = 0; n < 15; ++n) {
            a += angle_deg(p.nodes[n], &clip.nodes[(t * 15 + n) * 9]);
            const int j = kNodeJoints[n];
            double s = 0.0;
            for (int c = 0; c < 3; ++c) {
                const double e = static_cast<double>(p.positions[j][c]) - clip.pos[(t * 24 + j) * 3 + c];
                s += e * e;
            }
            d += std::sqrt(s);
        }
        ang.push_back(a / 15.0);
        pos.push_back(100.0 * d / 15.0);
        std::printf("frame %5zu  Ang Err %8.3f deg  Pos Err %8.3f cm\n", t, ang.back(), pos.back());
    }
};

double mean(const std::vector<double> &v) {
    double s = 0.0;
    for (double x : v) {
        s += x;
    }
    return s / static_cast<double>(v.size());
}

} // namespace

int main(int argc, char **argv) {
    const std::string model_path = argc > 1 ? argv[1] : "models/aagc-medium.onnx";
    const std::string clip_path = argc > 2 ? argv[2] : "target/examples/clip.bin";
    const uint32_t lookahead = argc > 3 ? static_cast<uint32_t>(std::atoi(argv[3])) : 5;
    try {
        const aagc::files::Sequence clip = aagc::files::read_sequence(clip_path);
        if (!clip.has_truth) {
            std::fprintf(stderr, "%s has no ground truth\n", clip_path.c_str());
            return 1;
        }
        const aagc::Model model(model_path);
        aagc::Session session(model, lookahead);
        std::printf("model %s: hidden %u; clip %s: %u frames; lookahead %u (%.1f ms)\n", model_path.c_str(),
                    model.info().hidden, clip_path.c_str(), clip.frames, lookahead,
                    session.latency().seconds * 1000.0);
        Errors e;
        for (std::size_t t = 0; t < clip.frames; ++t) {
            if (std::optional<aagc::Pose> p = session.push(clip.frame(t))) {
                e.add(*p, clip);
            }
        }
        for (const aagc::Pose &p : session.flush()) {
            e.add(p, clip);
        }
        std::printf("mean over %zu frames: Ang Err %.3f deg, Pos Err %.3f cm\n", e.ang.size(), mean(e.ang),
                    mean(e.pos));
    } catch (const std::exception &ex) {
        std::fprintf(stderr, "error: %s\n", ex.what());
        return 1;
    }
    return 0;
}
