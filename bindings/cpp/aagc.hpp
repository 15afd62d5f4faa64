// aagc.hpp: C++17 RAII wrapper of libaagc's C API (include/aagc.h). Header-only.
//
//     #include "aagc.hpp"
//     aagc::Model model("model.onnx");
//     aagc::Session session(model, 5);                 // lookahead 5 frames
//     aagc::Frame f = aagc::Frame::quaternions(q, acc); // q[6][4] wxyz, acc[6][3] m/s²
//     if (auto pose = session.push(f)) { use(pose->positions); }
//     for (const aagc::Pose &p : session.flush()) { use(p); }
//
// Build: add `-I include -I bindings/cpp` and link `-L target/release -laagc` (plus
// `-Wl,-rpath,...` or LD_LIBRARY_PATH to find libaagc.so at run time).
//
// Errors: every failing C call throws aagc::Error, which carries the status (aagc::Status,
// the values of AagcStatus) and the library's thread-local message (aagc_last_error).
// Destructors never throw (a failing free is ignored: it can only report an invalid handle).
//
// Ownership: Model, Session and Calibration own one C handle each; they are movable, not
// copyable. A Model may be destroyed while its sessions live (they keep what they need).
// Thread safety is the C API's: one Model serves sessions on any number of threads; use one
// Session per thread (calls on one session are serialised by the library).
//
// Frames and units (the C API's): SMPL world axes (+Y up, +Z the subject's front, +X the
// subject's left), metres, m/s²; orientations sensor → world, quaternions wxyz, matrices
// row-major. Sensor order: left forearm, right forearm, left shank, right shank, head, pelvis.
#ifndef AAGC_HPP
#define AAGC_HPP

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "aagc.h"

namespace aagc {

/// The C status codes (AagcStatus), same values.
enum class Status : int {
    Ok = AAGC_OK,
    NullArgument = AAGC_NULL_ARGUMENT,
    BadLength = AAGC_BAD_LENGTH,
    BadValue = AAGC_BAD_VALUE,
    Io = AAGC_IO,
    BadModel = AAGC_BAD_MODEL,
    WrongState = AAGC_WRONG_STATE,
    InvalidHandle = AAGC_INVALID_HANDLE,
    Panic = AAGC_PANIC,
    Internal = AAGC_INTERNAL,
};

/// The pose held during calibration.
enum class HeldPose : uint32_t { TPose = AAGC_TPOSE, NPose = AAGC_NPOSE };

/// One output pose (the C struct: frame, nodes[15][9], global[24][9], local[24][9],
/// local_quat_wxyz[24][4], positions[24][3]; with a root-motion head has_root 1, contact[2],
/// root_velocity[3] and translation[3], the root's world position in metres).
using Pose = AagcPose;
/// Facts of a loaded model.
using ModelInfo = AagcModelInfo;

/// The calling thread's last error message ("" if none).
inline std::string last_error() {
    std::size_t n = aagc_last_error(nullptr, 0);
    std::string s(n + 1, '\0');
    aagc_last_error(&s[0], s.size());
    s.resize(n);
    return s;
}

/// A failed libaagc call: its status and message.
class Error : public std::runtime_error {
public:
    Error(Status status, const std::string &message)
        : std::runtime_error(std::string(aagc_status_name(static_cast<int32_t>(status))) + ": " +
                             message),
          status_(status), message_(message) {}

    /// The C status.
    Status status() const noexcept { return status_; }
    /// The library's message (without the status name).
    const std::string &message() const noexcept { return message_; }

private:
    Status status_;
    std::string message_;
};

/// Throws Error unless `s` is AAGC_OK.
inline void check(AagcStatus s) {
    if (s != AAGC_OK) {
        throw Error(static_cast<Status>(s), last_error());
    }
}

/// The library's version string ("0.1.0").
inline std::string version() { return aagc_version(); }

/// One frame of the six sensors (the C struct with builders).
struct Frame : AagcFrame {
    Frame() : AagcFrame{} {}

    /// Quaternions wxyz `q[6][4]` and accelerations `acc[6][3]` (m/s²).
    static Frame quaternions(const float (&q)[6][4], const float (&acc)[6][3]) {
        Frame f;
        f.orientation_kind = AAGC_ORIENTATION_QUAT_WXYZ;
        for (int k = 0; k < 6; ++k) {
            std::memcpy(f.orientation[k], q[k], sizeof q[k]);
        }
        std::memcpy(f.acceleration, acc, sizeof f.acceleration);
        return f;
    }

    /// Row-major rotation matrices `m[6][9]` and accelerations `acc[6][3]` (m/s²).
    static Frame matrices(const float (&m)[6][9], const float (&acc)[6][3]) {
        Frame f;
        f.orientation_kind = AAGC_ORIENTATION_MATRIX;
        std::memcpy(f.orientation, m, sizeof f.orientation);
        std::memcpy(f.acceleration, acc, sizeof f.acceleration);
        return f;
    }

    /// From flat arrays: `ori` holds 6×4 (quaternion kind) or 6×9 (matrix kind) floats,
    /// `acc` 6×3.
    static Frame from_flat(uint32_t kind, const float *ori, const float *acc) {
        Frame f;
        f.orientation_kind = kind;
        const int width = kind == AAGC_ORIENTATION_QUAT_WXYZ ? 4 : 9;
        for (int k = 0; k < 6; ++k) {
            std::memcpy(f.orientation[k], ori + k * width, sizeof(float) * width);
        }
        std::memcpy(f.acceleration, acc, sizeof f.acceleration);
        return f;
    }
};

namespace detail {
// One owned handle of type H, freed by Free; movable, not copyable.
template <class H, AagcStatus (*Free)(H *)> class Handle {
public:
    Handle() = default;
    explicit Handle(H *h) : h_(h) {}
    Handle(const Handle &) = delete;
    Handle &operator=(const Handle &) = delete;
    Handle(Handle &&o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
    Handle &operator=(Handle &&o) noexcept {
        if (this != &o) {
            reset();
            h_ = std::exchange(o.h_, nullptr);
        }
        return *this;
    }
    ~Handle() { reset(); }

    H *get() const noexcept { return h_; }
    void reset() noexcept {
        if (h_ != nullptr) {
            (void)Free(h_);
            h_ = nullptr;
        }
    }

private:
    H *h_ = nullptr;
};
} // namespace detail

/// A loaded model file. Thread-safe.
class Calibration;

class Model {
public:
    /// Loads `path` (an `aagc export` ONNX file), its recurrent weights stored in `precision`
    /// (`AAGC_PRECISION_F32` or `AAGC_PRECISION_BF16`). Throws Error (Io, BadModel, ...).
    explicit Model(const std::string &path, uint32_t precision = AAGC_PRECISION_F32) {
        AagcModel *m = nullptr;
        check(aagc_model_load_with_precision(path.c_str(), precision, &m));
        h_ = Handle(m);
    }

    /// A model from the bytes of an `aagc export` file held in memory (an asset inside a
    /// package, a download); the bytes are read during the call only. Errors name `<memory>`.
    static Model from_bytes(const void *data, std::size_t len,
                            uint32_t precision = AAGC_PRECISION_F32) {
        AagcModel *m = nullptr;
        check(aagc_model_load_bytes_with_precision(static_cast<const uint8_t *>(data), len,
                                                   precision, &m));
        return Model(Handle(m));
    }

    /// Hidden size, layers, nodes, bidirectional, fps.
    ModelInfo info() const {
        ModelInfo i{};
        check(aagc_model_info(h_.get(), &i));
        return i;
    }

    /// Runs a whole recording offline (aagc_model_run): one pose per frame, what a session
    /// whose lookahead covers the recording gives (within 1e-5); with a finished `calibration`
    /// the frames are raw readings. Defined after Calibration.
    std::vector<Pose> run(const std::vector<AagcFrame> &frames, const Calibration *calibration = nullptr) const;

    /// The C handle (still owned by this object).
    AagcModel *get() const noexcept { return h_.get(); }

private:
    using Handle = detail::Handle<AagcModel, aagc_model_free>;
    explicit Model(Handle h) : h_(std::move(h)) {}
    Handle h_;
};

/// Calibration options (the C struct); `CalibrationOptions::defaults()` gives the library's.
struct CalibrationOptions : AagcCalibrationOptions {
    /// The library's defaults: +Z up, free acceleration in the inertial frame, g = 9.80665,
    /// acceleration offsets on, at least 30 held frames, spread <= 5 deg, rest acc <= 2 m/s².
    static CalibrationOptions defaults() {
        CalibrationOptions o{};
        check(aagc_calibration_default_options(&o));
        return o;
    }

private:
    CalibrationOptions() : AagcCalibrationOptions{} {}
};

/// How a calibration finds its heading (the C struct with builders).
struct Heading : AagcHeading {
    Heading() : AagcHeading{} {}

    /// TransPose's method: sensor `sensor` (default 0, left forearm) held still with its axes
    /// on the SMPL axes (x left, y up, z forward) during the alignment frames.
    static Heading aligned_sensor(uint32_t sensor = 0) {
        Heading h;
        h.kind = AAGC_HEADING_ALIGNED_SENSOR;
        h.sensor = sensor;
        return h;
    }
    /// The subject faced `facing` (inertial coordinates) in the held pose.
    static Heading facing_direction(double x, double y, double z) {
        Heading h;
        h.kind = AAGC_HEADING_FACING;
        h.facing[0] = x;
        h.facing[1] = y;
        h.facing[2] = z;
        return h;
    }
    /// R_MI (inertial -> SMPL world, row-major) is known.
    static Heading known(const double (&r_mi)[9]) {
        Heading h;
        h.kind = AAGC_HEADING_KNOWN;
        std::memcpy(h.r_mi, r_mi, sizeof h.r_mi);
        return h;
    }
    /// From a held T-pose and a held N-pose facing the same way.
    static Heading tpose_npose() {
        Heading h;
        h.kind = AAGC_HEADING_TPOSE_NPOSE;
        return h;
    }
};

/// Calibration of raw sensors: alignment frames, held-pose frames, finish().
class Calibration {
public:
    /// With the library's default options.
    Calibration() { init(nullptr); }
    /// With `options` (start from CalibrationOptions::defaults()).
    explicit Calibration(const AagcCalibrationOptions &options) { init(&options); }

    /// A finished calibration from stored parts and the options it was made with.
    static Calibration from_parts(const AagcCalibrationParts &parts, const AagcCalibrationOptions *options = nullptr) {
        AagcCalibration *c = nullptr;
        check(aagc_calibration_from_parts(options, &parts, &c));
        return Calibration(c);
    }

    /// Adds one raw frame of the aligned-sensor recording.
    void add_alignment_frame(const AagcFrame &raw) { check(aagc_calibration_add_alignment_frame(h_.get(), &raw)); }
    /// Adds one raw frame of the subject holding `pose`.
    void add_held_frame(const AagcFrame &raw, HeldPose pose = HeldPose::TPose) {
        check(aagc_calibration_add_held_frame(h_.get(), static_cast<uint32_t>(pose), &raw));
    }
    /// Computes the calibration.
    void finish(const Heading &heading) { check(aagc_calibration_finish(h_.get(), &heading)); }

    /// Whether finish() succeeded.
    bool finished() const {
        uint8_t f = 0;
        check(aagc_calibration_is_finished(h_.get(), &f));
        return f != 0;
    }

    /// The finished calibration's numbers (to store it).
    AagcCalibrationParts parts() const {
        AagcCalibrationParts p{};
        check(aagc_calibration_parts(h_.get(), &p));
        return p;
    }

    /// One raw frame to calibrated data (matrix kind, SMPL world frame).
    Frame apply(const AagcFrame &raw) const {
        Frame out;
        check(aagc_calibration_apply(h_.get(), &raw, &out));
        return out;
    }

    /// The C handle (still owned by this object).
    AagcCalibration *get() const noexcept { return h_.get(); }

private:
    explicit Calibration(AagcCalibration *c) : h_(c) {}
    void init(const AagcCalibrationOptions *o) {
        AagcCalibration *c = nullptr;
        check(aagc_calibration_new(o, &c));
        h_ = Handle(c);
    }
    using Handle = detail::Handle<AagcCalibration, aagc_calibration_free>;
    Handle h_;
};

/// The lookahead of a session in frames and seconds.
struct Latency {
    uint32_t frames;
    double seconds;
};

/// One stream through a model with a fixed lookahead.
inline std::vector<Pose> Model::run(const std::vector<AagcFrame> &frames, const Calibration *calibration) const {
    std::vector<Pose> out(frames.size());
    check(aagc_model_run(h_.get(), frames.empty() ? nullptr : frames.data(), frames.size(),
                         calibration == nullptr ? nullptr : calibration->get(), out.empty() ? nullptr : out.data()));
    return out;
}

class Session {
public:
    /// A session on `model` with `lookahead` frames (0 for causal models).
    Session(const Model &model, uint32_t lookahead) {
        AagcSession *s = nullptr;
        check(aagc_session_new(model.get(), lookahead, &s));
        h_ = Handle(s);
    }

    /// Pushes one frame; the pose of frame `pushed - 1 - lookahead` once it is due.
    std::optional<Pose> push(const AagcFrame &frame) {
        Pose p;
        uint8_t has = 0;
        check(aagc_session_push(h_.get(), &frame, &p, &has));
        if (has == 0) {
            return std::nullopt;
        }
        return p;
    }

    /// Pushes one sample taken at `timestamp` seconds (increasing, any rate): resampled onto
    /// the model's 60 Hz grid (aagc_session_push_at: interpolation, repeated timestamps
    /// ignored, gaps up to set_max_gap bridged, a longer gap restarts the stream after
    /// returning its pending poses). The poses that became ready, in frame order. A session
    /// takes push_at or push, not both, until reset().
    std::vector<Pose> push_at(double timestamp, const AagcFrame &frame) {
        std::size_t cap = 0;
        check(aagc_session_push_at_capacity(h_.get(), &cap));
        std::vector<Pose> out(cap);
        std::size_t written = 0;
        check(aagc_session_push_at(h_.get(), timestamp, &frame, out.data(), out.size(), &written));
        out.resize(written);
        return out;
    }

    /// The longest gap between timestamped samples bridged by interpolation, seconds (default
    /// 0.25; 2/60 to 2).
    void set_max_gap(double seconds) { check(aagc_session_set_max_gap(h_.get(), seconds)); }

    /// Ends the stream: the poses still pending, in frame order. Push needs reset() after.
    std::vector<Pose> flush() {
        std::vector<Pose> out(pending());
        std::size_t written = 0;
        check(aagc_session_flush(h_.get(), out.empty() ? nullptr : out.data(), out.size(), &written));
        out.resize(written);
        return out;
    }

    /// Frames pushed but not yet emitted.
    std::size_t pending() const {
        std::size_t n = 0;
        check(aagc_session_pending(h_.get(), &n));
        return n;
    }

    /// Forgets every frame and state (keeps the calibration).
    void reset() { check(aagc_session_reset(h_.get())); }

    /// Lets the session's large products (paper size) use up to `threads` threads (1 to 16;
    /// 1 by default); poses are bitwise those of one thread.
    void set_threads(std::uint32_t threads) { check(aagc_session_set_threads(h_.get(), threads)); }

    /// The lookahead in frames and seconds.
    Latency latency() const {
        Latency l{0, 0.0};
        check(aagc_session_latency(h_.get(), &l.frames, &l.seconds));
        return l;
    }

    /// Attaches a copy of a finished calibration: push then takes raw sensor data.
    void set_calibration(const Calibration &c) { check(aagc_session_set_calibration(h_.get(), c.get())); }

    /// The C handle (still owned by this object).
    AagcSession *get() const noexcept { return h_.get(); }

private:
    using Handle = detail::Handle<AagcSession, aagc_session_free>;
    Handle h_;
};

/// Pushes `frames[k]` into `*sessions[k]` for every k in one call (`aagc_sessions_push`):
/// sessions of one model, each once; their products run together and the poses are bitwise
/// those of separate pushes. On any error (an exception naming the session's index) no
/// session changes.
inline std::vector<std::optional<Pose>> push_sessions(const std::vector<Session *> &sessions,
                                                      const std::vector<AagcFrame> &frames) {
    if (frames.size() != sessions.size()) {
        throw Error(Status::BadLength, "push_sessions: " + std::to_string(frames.size()) + " frames for " +
                                           std::to_string(sessions.size()) + " sessions");
    }
    std::vector<AagcSession *> handles;
    handles.reserve(sessions.size());
    for (Session *s : sessions) {
        handles.push_back(s == nullptr ? nullptr : s->get());
    }
    std::vector<Pose> poses(sessions.size());
    std::vector<uint8_t> has(sessions.size(), 0);
    check(aagc_sessions_push(handles.data(), handles.size(), frames.data(), poses.data(), has.data()));
    std::vector<std::optional<Pose>> out(sessions.size());
    for (std::size_t k = 0; k < sessions.size(); ++k) {
        if (has[k] == 1) {
            out[k] = poses[k];
        }
    }
    return out;
}

} // namespace aagc

#endif // AAGC_HPP
