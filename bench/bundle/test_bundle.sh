#!/usr/bin/env bash
# The benchmark bundle's test (.ci/test runs it): builds the bundle from this tree (bench/bundle.sh, which
# fails unless check.sh passes), shows that check.sh rejects a bundle that lacks one of its libraries, runs the
# lean build's image back-end tests, then `run.sh --quick` on PoCL with an ICD vendors folder that run.sh
# writes itself and that must hold PoCL alone, and compares the top-level keys of its JSON with the full
# PoCL run kept in bench/results/bundle/ (a GPU's file has the same keys: run.sh writes them all on every
# device). WORK (default: a fresh temporary folder) keeps the bundle and the results.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${1:-$(mktemp -d /tmp/nerfcl-bundle-test.XXXXXX)}"
mkdir -p "$work"
bundle="$work/nerfcl-bundle"
rm -rf "$bundle" "$work/broken" "$work/results"

bash "$root/bench/bundle.sh" "$bundle"

# check.sh can fail: the same bundle without libz.so.1 (libzip's dependency) is refused.
cp -a "$bundle" "$work/broken"
rm "$work/broken/lib/libz.so.1"
if bash "$work/broken/check.sh" "$work/broken" > "$work/broken.log" 2>&1; then
  echo "test_bundle: check.sh accepted a bundle without lib/libz.so.1" >&2
  exit 1
fi
grep -q "libz.so.1" "$work/broken.log" || { echo "test_bundle: check.sh did not name libz.so.1" >&2; exit 1; }
rm -rf "$work/broken"

# The stb back-end against OpenImageIO's recorded decodes and the shared image cases.
ctest --test-dir "${NERFCL_LEAN_BUILD:-$root/build-lean}" --output-on-failure -R '^image_io$'

# The quick run, with no ICD setting of the caller's: run.sh finds PoCL and writes its own folder.
env -u OCL_ICD_VENDORS -u NERFCL_DEVICE "$bundle/run.sh" --quick --write-icd --out "$work/results"
icds="$(cd "$work/results/icd" && ls)"
[ "$icds" = "pocl.icd" ] || { echo "test_bundle: the ICD folder holds '$icds', expected pocl.icd alone" >&2; exit 1; }

# Same top-level keys as the kept full run (nlohmann's dump(2) and run.sh both indent them by two spaces).
keys() { grep -oE '^  "[^"]+":' "$1" | sort; }
reference="$(ls "$root"/bench/results/bundle/*.json | grep -v '/record\.json$' | head -1)"
quick="$(ls "$work"/results/*.json | head -1)"
if ! diff <(keys "$reference") <(keys "$quick"); then
  echo "test_bundle: $quick and $reference have different top-level keys (above); if run.sh or bench all" \
    "changed them on purpose, replace the reference with a new full run (bench/results/bundle/record.json)" >&2
  exit 1
fi
grep -q '"exit": 0, "test_cases": [1-9]' "$quick" || { echo "test_bundle: no kernel test ran in $quick" >&2; exit 1; }
echo "test_bundle: passed ($work)"
