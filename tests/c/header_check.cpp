/*
 * header_check.cpp: include/aagc.h compiles as strict C++17 (cbindgen's extern "C" block,
 * typedef'd structs and the status enum), its layouts are the documented ones, and the
 * functions link and run.
 *
 * Build and run (from the repository root; tools/check does exactly this):
 *   cargo build -p aagc-ffi --locked
 *   g++ -std=c++17 -Wall -Wextra -Werror -pedantic -Iinclude tests/c/header_check.cpp \
 *       -Ltarget/debug -laagc -Wl,-rpath,"$PWD/target/debug" -o target/tmp/abi/header_check
 *   target/tmp/abi/header_check
 */
#include "aagc.h"

#include <cstddef>
#include <cstdio>
#include <cstring>
#include <string>
#include <type_traits>

static_assert(std::is_standard_layout<AagcFrame>::value && std::is_trivially_copyable<AagcFrame>::value,
              "AagcFrame is plain data");
static_assert(std::is_standard_layout<AagcPose>::value && std::is_trivially_copyable<AagcPose>::value,
              "AagcPose is plain data");
static_assert(sizeof(AagcFrame) == 292 && alignof(AagcFrame) == 4, "AagcFrame layout");
static_assert(sizeof(AagcPose) == 2984 && alignof(AagcPose) == 8, "AagcPose layout");
static_assert(offsetof(AagcPose, has_root) == 2948 && offsetof(AagcPose, translation) == 2972,
              "AagcPose has no padding: has_root follows the positions, translation ends the struct");
static_assert(sizeof(AagcModelInfo) == 32 && offsetof(AagcModelInfo, reserved) == 28, "AagcModelInfo layout");
static_assert(sizeof(AagcCalibrationOptions) == 64, "AagcCalibrationOptions layout");
static_assert(sizeof(AagcHeading) == 104, "AagcHeading layout");
static_assert(sizeof(AagcCalibrationParts) == 648, "AagcCalibrationParts layout");
static_assert(AAGC_OK == 0 && AAGC_INVALID_HANDLE == 7 && AAGC_INTERNAL == 9, "status values");
static_assert(AAGC_NUM_SENSORS == 6 && AAGC_NUM_NODES == 15 && AAGC_NUM_JOINTS == 24, "sizes");

int main() {
    const std::string want = std::to_string(AAGC_VERSION_MAJOR) + "." +
                             std::to_string(AAGC_VERSION_MINOR) + "." +
                             std::to_string(AAGC_VERSION_PATCH);
    int failed = 0;
    failed += want != aagc_version();
    failed += std::strcmp(aagc_status_name(AAGC_BAD_LENGTH), "AAGC_BAD_LENGTH") != 0;
    AagcModel *model = nullptr;
    aagc_clear_last_error();
    failed += aagc_model_load(nullptr, &model) != AAGC_NULL_ARGUMENT || model != nullptr;
    char buf[256];
    failed += aagc_last_error(buf, sizeof buf) == 0;
    failed += aagc_model_free(nullptr) != AAGC_OK;
    std::printf("header_check (C++17): libaagc %s, %s\n", aagc_version(), failed ? "FAILED" : "ok");
    std::printf("%d passed, %d failed\n", failed ? 0 : 1, failed ? 1 : 0);
    return failed ? 1 : 0;
}
