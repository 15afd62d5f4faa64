# A CMake project that builds examples/c/stream_clip.c against libaagc, found with pkg-config
# (aagc.pc, see aagc.pc.in / gen-pc.sh) or, without it, from AAGC_ROOT (a checkout: include/
# and target/release/).
#
# Build and run from the repository root (needs cmake >= 3.16 and pkg-config):
#   cargo build --release -p aagc-ffi
#   cargo test -p aagc-tests --test bindings_scenario      # the clip and model the example reads
#   mkdir -p target/release/pkgconfig
#   examples/cmake/gen-pc.sh "$PWD/include" "$PWD/target/release" > target/release/pkgconfig/aagc.pc
#   PKG_CONFIG_PATH="$PWD/target/release/pkgconfig" cmake -S examples/cmake -B target/cmake-example
#   cmake --build target/cmake-example
#   target/cmake-example/stream_clip_c       # prints per-frame and mean Ang Err / Pos Err
# Without pkg-config: cmake -S examples/cmake -B target/cmake-example -DAAGC_ROOT="$PWD"
cmake_minimum_required(VERSION 3.16)
project(aagc_example C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)

find_package(PkgConfig QUIET)
if(PKG_CONFIG_FOUND)
    pkg_check_modules(AAGC IMPORTED_TARGET aagc)
endif()

add_executable(stream_clip_c ${CMAKE_CURRENT_SOURCE_DIR}/../c/stream_clip.c)
target_compile_options(stream_clip_c PRIVATE -Wall -Wextra -Werror -pedantic)

if(AAGC_FOUND)
    message(STATUS "libaagc ${AAGC_VERSION} from pkg-config")
    target_link_libraries(stream_clip_c PRIVATE PkgConfig::AAGC m)
else()
    set(AAGC_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." CACHE PATH "libaagc checkout")
    find_path(AAGC_INCLUDE_DIR aagc.h PATHS "${AAGC_ROOT}/include" NO_DEFAULT_PATH REQUIRED)
    find_library(AAGC_LIBRARY aagc PATHS "${AAGC_ROOT}/target/release" NO_DEFAULT_PATH REQUIRED)
    message(STATUS "libaagc: ${AAGC_LIBRARY} (no aagc.pc found)")
    target_include_directories(stream_clip_c PRIVATE "${AAGC_INCLUDE_DIR}")
    target_link_libraries(stream_clip_c PRIVATE "${AAGC_LIBRARY}" m)
    get_filename_component(AAGC_LIBDIR "${AAGC_LIBRARY}" DIRECTORY)
    set_target_properties(stream_clip_c PROPERTIES BUILD_RPATH "${AAGC_LIBDIR}")
endif()
