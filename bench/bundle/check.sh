#!/usr/bin/env bash
# check.sh BUNDLE: the benchmark bundle is self-contained. It holds the files run.sh needs, is at most 30 MB,
# and every ELF file in it needs only glibc (libc, libm, libdl, libpthread, librt, the dynamic loader), the
# C++ runtime (libstdc++, libgcc_s) and libraries of the bundle itself; its executables find those through
# RPATH $ORIGIN/../lib. Prints the ldd list and the newest glibc symbol version the files ask for.
set -euo pipefail
[ $# -eq 1 ] || { echo "usage: check.sh BUNDLE" >&2; exit 2; }
bundle="$(cd "$1" && pwd)"
problems=0
fail() { echo "check: $*" >&2; problems=$((problems + 1)); }

for file in run.sh check.sh README.md VERSION bin/nerfcl bin/nerfcl_tests lib/libOpenCL.so.1 configs/cpu-hash-skip.json \
  configs/seed.json data/lego_100/transforms_train.json data/lego_100/transforms_test.json \
  data/tiny_nerf/tiny_nerf_lego_derived.npz; do
  [ -e "$bundle/$file" ] || fail "missing $file"
done

limit=$((30 * 1000 * 1000))
bytes="$(du -sb "$bundle" | cut -f1)"
echo "size: $bytes bytes (limit $limit)"
[ "$bytes" -le "$limit" ] || fail "the bundle is $bytes bytes, over $limit"

allowed='^(linux-vdso\.so\.1|/lib64/ld-linux-x86-64\.so\.2|ld-linux-x86-64\.so\.2|libc\.so\.6|libm\.so\.6|libdl\.so\.2|libpthread\.so\.0|librt\.so\.1|libstdc\+\+\.so\.6|libgcc_s\.so\.1)$'
elfs=()
while IFS= read -r -d '' file; do
  [ "$(head -c 4 "$file" | od -An -c | tr -d ' ')" = "177ELF" ] && elfs+=("$file")
done < <(find "$bundle/bin" "$bundle/lib" -type f -print0)
[ ${#elfs[@]} -gt 0 ] || fail "no ELF files in bin/ and lib/"
for file in "${elfs[@]}"; do
  rel="${file#"$bundle"/}"
  echo "ldd $rel:"
  ldd_out="$(ldd "$file" 2>&1)" || fail "ldd failed on $rel: $ldd_out"
  while IFS= read -r line; do
    line="${line#"${line%%[![:space:]]*}"}"
    [ -n "$line" ] || continue
    soname="${line%% *}"
    target=""
    [[ "$line" == *" => "* ]] && target="$(printf '%s' "${line#* => }" | sed 's/ (0x[0-9a-f]*)$//')"
    if [[ "$line" == *"not found"* ]]; then
      fail "$rel: $soname not found"
      echo "  $line"
    elif [[ "$soname" =~ $allowed ]]; then
      echo "  $soname (system: glibc / C++ runtime)"
    elif [ -n "$target" ] && [[ "$(readlink -f "$target")" == "$bundle/lib/"* ]]; then
      echo "  $soname => bundle lib/$(basename "$target")"
    elif [[ "$rel" == lib/* ]] && [ -e "$bundle/lib/$soname" ]; then
      # ldd of a library alone searches the system; loaded by the executables, their DT_RPATH finds this one.
      echo "  $soname => bundle lib/$soname (through the executables' RPATH)"
    else
      fail "$rel needs $soname from outside the bundle (${target:-?})"
      echo "  $line"
    fi
  done <<< "$ldd_out"
done

# The bundle's libraries carry no search path of their own (a RUNPATH would hide the executables' RPATH).
for file in "${elfs[@]}"; do
  rel="${file#"$bundle"/}"
  [[ "$rel" == lib/* ]] || continue
  if readelf -d "$file" | grep -qE '\((RUNPATH|RPATH)\)'; then fail "$rel has its own RPATH/RUNPATH"; fi
done
# The executables look for the bundle's libraries next to themselves, whatever the working directory.
for exe in bin/nerfcl bin/nerfcl_tests; do
  [ -e "$bundle/$exe" ] || continue
  rpath="$(readelf -d "$bundle/$exe" | sed -n 's/.*(RPATH).*\[\(.*\)\]/\1/p')"
  [ "$rpath" = '$ORIGIN/../lib' ] || fail "$exe has RPATH '$rpath', expected \$ORIGIN/../lib (DT_RPATH, so that it also covers the libraries' own needs)"
done

newest="$(for file in "${elfs[@]}"; do objdump -T "$file" 2> /dev/null; done | grep -o 'GLIBC_[0-9.]*' | sort -t. -k1,1 -k2,2n -k3,3n -u | tail -1)"
echo "newest glibc symbol version needed: ${newest:-none} (the target's glibc must be at least this)"

if [ $problems -gt 0 ]; then
  echo "check: $problems problem(s) in $bundle" >&2
  exit 1
fi
echo "check: $bundle is self-contained"
