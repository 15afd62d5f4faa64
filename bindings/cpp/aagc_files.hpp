// aagc_files.hpp: readers of the bindings' scenario and clip files (C++17, header-only), as
// written by tests/tests/bindings_scenario.rs (layouts documented there and in
// bindings/README.md). Little-endian hosts only (checked at run time).
//
// Sequence file: magic "AAGCSEQ1", u32 frames T, u32 orientation kind (0 wxyz, 1 matrix),
// u32 has-truth, u32 reserved; f32 orientation[T][6][4|9], f32 acceleration[T][6][3], with
// truth f32 nodes[T][15][9] and f32 positions[T][24][3].
// Pose file: magic "AAGCPOS2", u32 poses N, u32 lookahead, u32 frames pushed, u32 poses from
// push; N records of 743 f32 (the float fields of AagcPose, in order: nodes, global, local,
// local_quat_wxyz, positions, contact, root_velocity, translation).
#ifndef AAGC_FILES_HPP
#define AAGC_FILES_HPP

#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

#include "aagc.hpp"

namespace aagc {
namespace files {

/// Floats per pose record.
constexpr std::size_t kPoseFloats = 15 * 9 + 24 * 9 + 24 * 9 + 24 * 4 + 24 * 3 + 2 + 3 + 3;

/// Frames of six sensors, flat row-major float arrays.
struct Sequence {
    uint32_t frames = 0;
    uint32_t kind = 0;        // AAGC_ORIENTATION_QUAT_WXYZ or AAGC_ORIENTATION_MATRIX
    bool has_truth = false;
    std::vector<float> ori;   // [T][6][4 or 9]
    std::vector<float> acc;   // [T][6][3], m/s²
    std::vector<float> nodes; // [T][15][9] true pelvis-relative node rotations
    std::vector<float> pos;   // [T][24][3] true positions, world axes, pelvis at origin, m

    std::size_t width() const { return kind == AAGC_ORIENTATION_QUAT_WXYZ ? 4 : 9; }
    /// Frame t as the C struct.
    Frame frame(std::size_t t) const {
        return Frame::from_flat(kind, &ori[t * 6 * width()], &acc[t * 6 * 3]);
    }
};

/// Reference poses: one AagcPose per record (frame = record index).
struct Poses {
    uint32_t lookahead = 0;
    uint32_t pushed = 0;
    uint32_t from_push = 0;
    std::vector<AagcPose> poses;
};

namespace detail {
inline std::vector<char> read_all(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        throw std::runtime_error(path + ": cannot open");
    }
    return std::vector<char>(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

inline uint32_t u32_at(const std::vector<char> &b, std::size_t off) {
    uint32_t v = 0;
    std::memcpy(&v, &b[off], 4);
    return v;
}

inline void check_host() {
    const uint32_t one = 1;
    unsigned char c = 0;
    std::memcpy(&c, &one, 1);
    if (c != 1) {
        throw std::runtime_error("aagc_files.hpp reads little-endian files on little-endian hosts only");
    }
}

inline void header(const std::vector<char> &b, const char *magic, const std::string &path) {
    check_host();
    if (b.size() < 24 || std::memcmp(b.data(), magic, 8) != 0) {
        throw std::runtime_error(path + ": not a " + std::string(magic, 8) + " file");
    }
}

inline std::vector<float> floats(const std::vector<char> &b, std::size_t &off, std::size_t n) {
    std::vector<float> v(n);
    if (n > 0) {
        std::memcpy(v.data(), &b[off], n * 4);
    }
    off += n * 4;
    return v;
}
} // namespace detail

/// Reads a sequence file.
inline Sequence read_sequence(const std::string &path) {
    std::vector<char> b = detail::read_all(path);
    detail::header(b, "AAGCSEQ1", path);
    Sequence s;
    s.frames = detail::u32_at(b, 8);
    s.kind = detail::u32_at(b, 12);
    s.has_truth = detail::u32_at(b, 16) != 0;
    if (s.kind != AAGC_ORIENTATION_QUAT_WXYZ && s.kind != AAGC_ORIENTATION_MATRIX) {
        throw std::runtime_error(path + ": unknown orientation kind");
    }
    const std::size_t t = s.frames;
    std::size_t want = t * 6 * s.width() + t * 6 * 3;
    if (s.has_truth) {
        want += t * 15 * 9 + t * 24 * 3;
    }
    if (b.size() != 24 + 4 * want) {
        throw std::runtime_error(path + ": size does not match its header");
    }
    std::size_t off = 24;
    s.ori = detail::floats(b, off, t * 6 * s.width());
    s.acc = detail::floats(b, off, t * 6 * 3);
    if (s.has_truth) {
        s.nodes = detail::floats(b, off, t * 15 * 9);
        s.pos = detail::floats(b, off, t * 24 * 3);
    }
    return s;
}

/// Reads a pose file.
inline Poses read_poses(const std::string &path) {
    std::vector<char> b = detail::read_all(path);
    detail::header(b, "AAGCPOS2", path);
    Poses p;
    const std::size_t n = detail::u32_at(b, 8);
    p.lookahead = detail::u32_at(b, 12);
    p.pushed = detail::u32_at(b, 16);
    p.from_push = detail::u32_at(b, 20);
    if (b.size() != 24 + 4 * n * kPoseFloats) {
        throw std::runtime_error(path + ": size does not match its header");
    }
    std::size_t off = 24;
    for (std::size_t i = 0; i < n; ++i) {
        AagcPose q{};
        q.frame = i;
        std::vector<float> r = detail::floats(b, off, kPoseFloats);
        const float *f = r.data();
        std::memcpy(q.nodes, f, sizeof q.nodes);
        f += 15 * 9;
        std::memcpy(q.global, f, sizeof q.global);
        f += 24 * 9;
        std::memcpy(q.local, f, sizeof q.local);
        f += 24 * 9;
        std::memcpy(q.local_quat_wxyz, f, sizeof q.local_quat_wxyz);
        f += 24 * 4;
        std::memcpy(q.positions, f, sizeof q.positions);
        f += 24 * 3;
        std::memcpy(q.contact, f, sizeof q.contact);
        f += 2;
        std::memcpy(q.root_velocity, f, sizeof q.root_velocity);
        f += 3;
        std::memcpy(q.translation, f, sizeof q.translation);
        p.poses.push_back(q);
    }
    return p;
}

} // namespace files
} // namespace aagc

#endif // AAGC_FILES_HPP
