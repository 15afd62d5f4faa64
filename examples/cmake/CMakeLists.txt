# A CMake project that builds the C and C++ examples (examples/c, examples/cpp) against an
# installed libaagc, found with find_package(aagc) (tools/install writes aagcConfig.cmake).
#
# From the repository root (cmake >= 3.16):
#   tools/install "$PWD/target/aagc-prefix"                 # release build, then install
#   cargo test -p aagc-tests --test bindings_scenario       # the clip and model the examples read
#   cmake -S examples/cmake -B target/cmake-example -DCMAKE_PREFIX_PATH="$PWD/target/aagc-prefix"
#   cmake --build target/cmake-example
#   target/cmake-example/stream_clip_c                      # per-frame and mean Ang Err / Pos Err
#   target/cmake-example/stream_clip_cpp
# With -DAAGC_EXAMPLE_STATIC=ON also stream_clip_c_static, linked with libaagc.a (aagc::aagc_static).
# The same through pkg-config:
#   PKG_CONFIG_PATH="$PWD/target/aagc-prefix/lib/pkgconfig" pkg-config --cflags --libs aagc
cmake_minimum_required(VERSION 3.16)
project(aagc_example C CXX)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
option(AAGC_EXAMPLE_STATIC "Also link the C example with libaagc.a" OFF)

find_package(aagc 0.1 CONFIG REQUIRED)
message(STATUS "libaagc ${aagc_VERSION} from ${aagc_DIR}")

set(examples "${CMAKE_CURRENT_SOURCE_DIR}/..")
add_executable(stream_clip_c "${examples}/c/stream_clip.c")
target_compile_options(stream_clip_c PRIVATE -Wall -Wextra -Werror -pedantic)
target_link_libraries(stream_clip_c PRIVATE aagc::aagc m)

add_executable(stream_clip_cpp "${examples}/cpp/stream_clip.cpp")
target_compile_options(stream_clip_cpp PRIVATE -Wall -Wextra -Werror -pedantic)
# aagc.hpp comes from the install; aagc_files.hpp (the examples' file reader, not installed) is
# copied alone from the checkout, so that the checkout's aagc.hpp cannot shadow the installed one.
configure_file("${examples}/../bindings/cpp/aagc_files.hpp" "${CMAKE_CURRENT_BINARY_DIR}/support/aagc_files.hpp"
               COPYONLY)
target_include_directories(stream_clip_cpp PRIVATE "${CMAKE_CURRENT_BINARY_DIR}/support")
target_link_libraries(stream_clip_cpp PRIVATE aagc::aagc)

if(AAGC_EXAMPLE_STATIC)
    if(NOT TARGET aagc::aagc_static)
        message(FATAL_ERROR "AAGC_EXAMPLE_STATIC: no libaagc.a in the prefix")
    endif()
    add_executable(stream_clip_c_static "${examples}/c/stream_clip.c")
    target_compile_options(stream_clip_c_static PRIVATE -Wall -Wextra -Werror -pedantic)
    target_link_libraries(stream_clip_c_static PRIVATE aagc::aagc_static m)
endif()
