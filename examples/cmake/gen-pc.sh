#!/usr/bin/env sh
# Writes aagc.pc (from examples/cmake/aagc.pc.in) to stdout for a header folder and a library
# folder; the version comes from the header's AAGC_VERSION_* macros.
#   examples/cmake/gen-pc.sh INCLUDEDIR LIBDIR > aagc.pc
# Example (from the repository root, after `cargo build --release -p aagc-ffi`):
#   mkdir -p target/release/pkgconfig
#   examples/cmake/gen-pc.sh "$PWD/include" "$PWD/target/release" > target/release/pkgconfig/aagc.pc
#   PKG_CONFIG_PATH=target/release/pkgconfig pkg-config --modversion aagc
set -eu
if [ $# -ne 2 ]; then
    echo "usage: $0 INCLUDEDIR LIBDIR" >&2
    exit 2
fi
here=$(dirname "$0")
header="$1/aagc.h"
[ -f "$header" ] || { echo "error: $header not found" >&2; exit 1; }
v() { sed -n "s/^#define AAGC_VERSION_$1 \([0-9]*\)$/\1/p" "$header"; }
version="$(v MAJOR).$(v MINOR).$(v PATCH)"
sed -e "s|@INCLUDEDIR@|$1|" -e "s|@LIBDIR@|$2|" -e "s|@VERSION@|$version|" \
    "$here/aagc.pc.in"
