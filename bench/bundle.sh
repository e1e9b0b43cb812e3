#!/usr/bin/env bash
# bash bench/bundle.sh OUT: configures and builds the lean nerfcl (-DNERFCL_LEAN=ON, in build-lean/ or
# $NERFCL_LEAN_BUILD) and writes OUT, a folder that runs nerfcl's kernel tests and benchmarks on any x86-64
# Linux machine with an OpenCL driver (docs/bundle.md): bin/ (nerfcl, nerfcl_tests, stripped), lib/ (the
# OpenCL ICD loader and libzip with its dependencies, from this machine), configs/, the lego scenes in data/,
# run.sh, check.sh and README.md. OUT must not exist or be empty; it is assembled beside itself and renamed
# into place only once check.sh passes.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
[ $# -eq 1 ] || { echo "usage: bash bench/bundle.sh OUT" >&2; exit 2; }
out="$1"
if [ -e "$out" ] && [ -n "$(ls -A "$out" 2> /dev/null)" ]; then
  echo "bundle: '$out' exists and is not empty" >&2
  exit 1
fi
build="${NERFCL_LEAN_BUILD:-$root/build-lean}"

cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DNERFCL_LEAN=ON -DNERFCL_BUILD_BENCH=OFF > /dev/null
cmake --build "$build" -j"$(nproc)"

mkdir -p "$(dirname "$out")"
stage="$(cd "$(dirname "$out")" && pwd)/.$(basename "$out").partial.$$"
trap 'rm -rf "$stage"' EXIT
rm -rf "$stage"
cmake --install "$build" --prefix "$stage" --strip > /dev/null

# lib/: every library the executables (and those libraries in turn) load that is not glibc or the C++ runtime,
# copied from wherever this machine's loader finds it, under its soname.
system='^(linux-vdso\.so\.1|ld-linux-x86-64\.so\.2|libc\.so\.6|libm\.so\.6|libdl\.so\.2|libpthread\.so\.0|librt\.so\.1|libstdc\+\+\.so\.6|libgcc_s\.so\.1)$'
mkdir -p "$stage/lib"
pending=("$stage/bin/nerfcl" "$stage/bin/nerfcl_tests")
while [ ${#pending[@]} -gt 0 ]; do
  file="${pending[0]}"
  pending=("${pending[@]:1}")
  while read -r soname arrow path _; do
    [ "$arrow" = "=>" ] || continue
    [[ "$(basename "$soname")" =~ $system ]] && continue
    [ -e "$stage/lib/$soname" ] && continue
    [ -f "$path" ] || { echo "bundle: $file needs $soname, which this machine does not have" >&2; exit 1; }
    cp -L "$path" "$stage/lib/$soname"
    chmod 644 "$stage/lib/$soname"
    strip --strip-unneeded "$stage/lib/$soname"
    pending+=("$stage/lib/$soname")
  done < <(ldd "$file")
done

mkdir -p "$stage/configs" "$stage/data/tiny_nerf"
cp "$root"/configs/*.json "$stage/configs/"
cp -r "$root/data/lego_100" "$stage/data/"  # the main job's scene (PNG, read through stb)
cp "$root/data/tiny_nerf/tiny_nerf_lego_derived.npz" "$stage/data/tiny_nerf/"  # the seed preset's scene
cp "$root/data/README.md" "$stage/data/README.md"  # where the scenes come from, their licences
cp "$root/bench/bundle/run.sh" "$root/bench/bundle/check.sh" "$stage/"
cp "$root/docs/bundle.md" "$stage/README.md"
chmod +x "$stage/run.sh" "$stage/check.sh"
{
  printf 'nerfcl %s (lean build, %s)\n' "$(git -C "$root" describe --always --dirty 2> /dev/null || echo unknown)" \
    "$(date -u +%Y-%m-%dT%H:%M:%SZ)"
  printf 'built on %s with %s\n' "$(. /etc/os-release && printf '%s' "$PRETTY_NAME")" "$(c++ --version | head -n 1)"
  printf 'lib/: %s\n' "$(cd "$stage/lib" && ls | tr '\n' ' ')"
} > "$stage/VERSION"

bash "$stage/check.sh" "$stage"
[ -d "$out" ] && rmdir "$out"
mv "$stage" "$out"
trap - EXIT
echo "bundle: wrote $out ($(du -sh "$out" | cut -f1))"
