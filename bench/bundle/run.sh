#!/usr/bin/env bash
# The benchmark bundle's one command (README.md beside it): finds the machine's OpenCL driver, then for each
# device under test runs the kernel tests, `nerfcl tune`, `nerfcl bench all`, the main job for two time
# budgets (each scored by `nerfcl eval`) and the seed preset for a fixed number of steps, and writes one JSON
# per device, with the same keys on every device, plus `nerfcl bench merge`'s table of them.
#
#   run.sh [--quick] [--device SEL] [--out DIR] [--write-icd] [--main-seconds A,B,...] [--tune-seconds N]
#          [--seed-steps N]
#
# --quick        a smoke run of every step: a kernel-test subset, a 10 s tune at 8192 rows, a 10 s quality
#                run, main jobs of 10 and 20 s scored on 5 views, 2 seed steps at 512 rays (minutes on a CPU)
# --device SEL   one device (index or name substring, as `nerfcl devices` lists; default $NERFCL_DEVICE,
#                else every GPU, else every CPU device)
# --out DIR      results folder (default: results/<UTC date-time>-<host> in the bundle)
# --write-icd    always use an ICD vendors folder of the drivers found here, never the system's
# --main-seconds the main job's budgets, one job each (default 120,600)
# --tune-seconds `nerfcl tune`'s time limit (default its own, 300 s)
# --seed-steps   steps of the seed preset (default 20)
#
# Exit status 0 when every step passed on every device; the JSON records each step's exit status.
set -uo pipefail  # not -e: a failed step is recorded and the next one still runs

here="$(cd "$(dirname "$0")" && pwd)"
nerfcl="$here/bin/nerfcl"
tests="$here/bin/nerfcl_tests"

quick=0
selector="${NERFCL_DEVICE:-}"
results=""
write_icd=0
main_seconds=""
seed_steps=""
tune_seconds=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1 ;;
    --device) selector="${2:?--device needs a value}"; shift ;;
    --out) results="${2:?--out needs a folder}"; shift ;;
    --write-icd) write_icd=1 ;;
    --main-seconds) main_seconds="${2:?--main-seconds needs A,B}"; shift ;;
    --seed-steps) seed_steps="${2:?--seed-steps needs a number}"; shift ;;
    --tune-seconds) tune_seconds="${2:?--tune-seconds needs a number}"; shift ;;
    -h | --help) sed -n '2,/^set -uo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) echo "run.sh: unknown option '$1' (see run.sh --help)" >&2; exit 2 ;;
  esac
  shift
done

# What each mode runs. The kernel tests: every kernel area (tests/cl, nn, render), or in --quick a subset of a
# minute or so on a 2-core CPU (one or two cases of each kind of kernel).
test_filter_full="[cl],[render],[occupancy],[nn],[nn_io],[hash],[tune]"
test_filter_quick="[random],[scan],[composite]~[stress],[adam],[activation],[sh],[loss]"
if [ $quick -eq 1 ]; then
  mode=quick; test_filter="$test_filter_quick"; tune_extra=(--time-limit 10 --rows 8192); quality_seconds=10
  main_seconds="${main_seconds:-10,20}"; eval_extra=(--max-views 5)
  seed_steps="${seed_steps:-2}"; seed_extra=(--batch-rays 512 --eval-views 0)
else
  mode=full; test_filter="$test_filter_full"; tune_extra=(); quality_seconds=60
  main_seconds="${main_seconds:-120,600}"; eval_extra=()
  seed_steps="${seed_steps:-20}"; seed_extra=()
fi
[[ "$main_seconds" =~ ^[1-9][0-9]*(,[1-9][0-9]*)*$ ]] || { echo "run.sh: --main-seconds wants A,B,... (whole seconds)" >&2; exit 2; }
if [ -n "$tune_seconds" ]; then
  [[ "$tune_seconds" =~ ^[1-9][0-9]*$ ]] || { echo "run.sh: --tune-seconds wants a positive number" >&2; exit 2; }
  if [ $quick -eq 1 ]; then tune_extra=(--time-limit "$tune_seconds" --rows 8192); else tune_extra=(--time-limit "$tune_seconds"); fi
fi
[[ "$seed_steps" =~ ^[1-9][0-9]*$ ]] || { echo "run.sh: --seed-steps wants a positive number" >&2; exit 2; }
IFS=, read -r -a budgets <<< "$main_seconds"

[ -n "$results" ] || results="$here/results/$(date -u +%Y%m%d-%H%M%S)-$(uname -n)"
mkdir -p "$results" || exit 1
results="$(cd "$results" && pwd)"
cd "$here" || exit 1  # configs/ and data/ are found from the working directory
log() { echo "run.sh: $*" | tee -a "$results/run.log" >&2; }
started=$(date -u +%Y-%m-%dT%H:%M:%SZ)
start_s=$(date +%s)

# ---- the OpenCL driver: the system's ICD folder, or one written here from the vendors' libraries found
# The vendors' ICD libraries (NVIDIA, AMD ROCm / legacy, Intel GPU and CPU runtimes, PoCL, Mesa Clover and
# Rusticl), searched in the linker cache, LD_LIBRARY_PATH and the folders where their packages put them.
find_vendor_libraries() {
  local names="libnvidia-opencl.so.1 libamdocl64.so libamdocl-orca64.so libigdrcl.so libintelocl.so libpocl.so.2
               libMesaOpenCL.so.1 librusticlOpenCL.so.1"
  local dirs="${LD_LIBRARY_PATH:-}"
  dirs="${dirs//:/ } /usr/lib/x86_64-linux-gnu /usr/lib64 /usr/lib /usr/local/lib /usr/local/lib64
         /usr/local/nvidia/lib64 /usr/local/nvidia/lib /usr/lib/x86_64-linux-gnu/nvidia/current /usr/lib/nvidia
         /usr/lib64/nvidia /usr/lib/wsl/lib /opt/rocm/lib /opt/rocm/opencl/lib /opt/rocm/opencl/lib/x86_64
         /opt/amdgpu-pro/lib64 /opt/amdgpu/lib64 /usr/lib/x86_64-linux-gnu/intel-opencl /usr/local/lib/intel-opencl
         /opt/intel/oneapi/lib/intel64 /opt/intel/opencl/lib64"
  local cache=""
  command -v ldconfig > /dev/null 2>&1 && cache="$(ldconfig -p 2> /dev/null)"
  [ -z "$cache" ] && [ -x /sbin/ldconfig ] && cache="$(/sbin/ldconfig -p 2> /dev/null)"
  local name dir path
  for name in $names; do
    path="$(printf '%s\n' "$cache" | awk -v n="$name" '$1 == n && /x86-64/ { print $NF; exit }')"
    if [ -z "$path" ]; then
      for dir in $dirs; do
        if [ -e "$dir/$name" ]; then path="$dir/$name"; break; fi
      done
    fi
    [ -n "$path" ] && printf '%s\n' "$path"
  done
}

icd_source=""
if [ $write_icd -eq 0 ] && [ -n "${OCL_ICD_VENDORS:-}" ]; then
  icd_source="given"  # the caller's choice, kept
elif [ $write_icd -eq 0 ] && ls /etc/OpenCL/vendors/*.icd > /dev/null 2>&1; then
  icd_source="system"
  export OCL_ICD_VENDORS=/etc/OpenCL/vendors
else
  icd_source="written"
  mkdir -p "$results/icd"
  found=0
  while IFS= read -r library; do
    [ -n "$library" ] || continue
    vendor="$(basename "$library")"
    vendor="${vendor%%.so*}"
    printf '%s\n' "$library" > "$results/icd/${vendor#lib}.icd"
    found=$((found + 1))
  done < <(find_vendor_libraries)
  if [ $found -eq 0 ]; then
    log "no OpenCL driver found (looked for libnvidia-opencl.so.1, libamdocl64.so, libigdrcl.so, libintelocl.so," \
      "libpocl.so.2, Mesa's). Install the vendor's OpenCL driver, or set OCL_ICD_VENDORS to a folder of .icd files."
    exit 1
  fi
  export OCL_ICD_VENDORS="$results/icd"
fi
icd_libraries="$(cat "$OCL_ICD_VENDORS"/*.icd 2> /dev/null | tr '\n' ' ')"
[ -f "$OCL_ICD_VENDORS" ] && icd_libraries="$(cat "$OCL_ICD_VENDORS")"
log "OpenCL drivers ($icd_source ICD vendors, $OCL_ICD_VENDORS): $icd_libraries"
# The tuning record of this run, kept with its results (the machine's own cache is left alone).
mkdir -p "$results/tuning"
export NERFCL_TUNING_FILE="$results/tuning/gemm_tuning.json"

# ---- 1. devices
if ! "$nerfcl" devices > "$results/devices.txt" 2>&1; then
  cat "$results/devices.txt" >&2
  log "nerfcl devices failed: no usable OpenCL device (see $results/devices.txt)"
  exit 1
fi
cat "$results/devices.txt"
# "[3] GPU  NVIDIA H100" -> index, type, name
mapfile -t device_lines < <(grep -E '^\[[0-9]+\] ' "$results/devices.txt")
chosen=()
if [ -n "$selector" ]; then
  index="$(NERFCL_DEVICE="$selector" "$nerfcl" devices 2>&1 | sed -n 's/^default: \[\([0-9]*\)\]$/\1/p')"
  [ -n "$index" ] || { log "no device matches '$selector' (see $results/devices.txt)"; exit 1; }
  chosen=("$index")
else
  for type in GPU CPU; do
    for line in "${device_lines[@]}"; do
      [[ "$line" =~ ^\[([0-9]+)\]\ $type\  ]] && chosen+=("${BASH_REMATCH[1]}")
    done
    [ ${#chosen[@]} -gt 0 ] && break
  done
  [ ${#chosen[@]} -gt 0 ] || chosen=(0)
fi

# ---- JSON helpers: strings escaped, files embedded as they are (nerfcl writes valid JSON), null when absent
json_string() {
  local s
  s="$(printf '%s' "$1" | tr -d '\000-\010\013\014\016-\037')"
  s="${s//\\/\\\\}"
  s="${s//\"/\\\"}"
  s="${s//$'\t'/\\t}"
  s="${s//$'\r'/}"
  s="${s//$'\n'/\\n}"
  printf '"%s"' "$s"
}
# (indented below the top level, so that only the device file's own keys sit two spaces in)
json_file() { if [ -s "$1" ]; then sed '2,$ s/^/      /' "$1"; else printf 'null'; fi; }
now_s() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$(now_s)" 'BEGIN { printf "%.1f", b - a }'; }
os_name="$(. /etc/os-release 2> /dev/null && printf '%s' "${PRETTY_NAME:-}")"
glibc="$(getconf GNU_LIBC_VERSION 2> /dev/null || true)"

failures=()
written=()
declare -A stems=()
for index in "${chosen[@]}"; do
  line="$(printf '%s\n' "${device_lines[@]}" | grep -E "^\[$index\] " | head -1)"
  name="$(printf '%s' "$line" | sed -E 's/^\[[0-9]+\] [A-Za-z]+  //')"
  stem="$(printf '%s' "$name" | LC_ALL=C sed 's/[^A-Za-z0-9-]/_/g')"
  [ -n "${stems[$stem]:-}" ] && stem="${stem}-$index"  # two devices of one name
  stems[$stem]=1
  dir="$results/$stem"
  mkdir -p "$dir"
  log "device $index: $name -> $dir"
  device_start=$(now_s)

  # ---- 2. the kernel tests on this device
  t0=$(now_s)
  log "  kernel tests ($test_filter)"
  NERFCL_DEVICE="$index" "$tests" "$test_filter" > "$dir/tests.log" 2>&1
  tests_rc=$?
  tests_s=$(elapsed "$t0")
  # Catch2's closing lines: "All tests passed (A assertions in C test cases)" or
  # "test cases: C | P passed | F failed" and "assertions: A | P passed | F failed".
  cases=0 cases_failed=0 assertions=0 assertions_failed=0
  if summary="$(grep -E '^All tests passed \(' "$dir/tests.log" | tail -1)" && [ -n "$summary" ]; then
    assertions="$(printf '%s' "$summary" | sed -E 's/.*\(([0-9]+) assertion.*/\1/')"
    cases="$(printf '%s' "$summary" | sed -E 's/.* in ([0-9]+) test case.*/\1/')"
  else
    cases="$(grep -E '^test cases:' "$dir/tests.log" | tail -1 | sed -E 's/^test cases: *([0-9]+).*/\1/')"
    cases_failed="$(grep -E '^test cases:' "$dir/tests.log" | tail -1 | sed -nE 's/.*\| *([0-9]+) failed.*/\1/p')"
    assertions="$(grep -E '^assertions:' "$dir/tests.log" | tail -1 | sed -E 's/^assertions: *([0-9]+).*/\1/')"
    assertions_failed="$(grep -E '^assertions:' "$dir/tests.log" | tail -1 | sed -nE 's/.*\| *([0-9]+) failed.*/\1/p')"
  fi
  [[ "$cases" =~ ^[0-9]+$ ]] || cases=0
  [[ "$cases_failed" =~ ^[0-9]+$ ]] || cases_failed=0
  [[ "$assertions" =~ ^[0-9]+$ ]] || assertions=0
  [[ "$assertions_failed" =~ ^[0-9]+$ ]] || assertions_failed=0
  if [ $tests_rc -ne 0 ] || [ "$cases" -eq 0 ]; then failures+=("$stem: kernel tests (exit $tests_rc, $cases_failed of $cases cases failed; $dir/tests.log)"); fi
  log "  kernel tests: exit $tests_rc, $cases test cases ($cases_failed failed), $assertions assertions, ${tests_s} s"

  # ---- 3. tune, then bench all (gemm, kernels, step, quality) with that tuning
  t0=$(now_s)
  log "  nerfcl tune ${tune_extra[*]}"
  "$nerfcl" tune --device "$index" "${tune_extra[@]}" > "$dir/tune.log" 2>&1
  tune_rc=$?
  tune_s=$(elapsed "$t0")
  [ $tune_rc -eq 0 ] || failures+=("$stem: tune (exit $tune_rc; $dir/tune.log)")
  t0=$(now_s)
  log "  nerfcl bench all (quality budget $quality_seconds s)"
  rm -rf "$dir/bench"
  "$nerfcl" bench all --device "$index" --json-dir "$dir/bench" --quality-seconds "$quality_seconds" \
    > "$dir/bench_all.log" 2>&1
  bench_rc=$?
  bench_s=$(elapsed "$t0")
  [ $bench_rc -eq 0 ] || failures+=("$stem: bench all (exit $bench_rc; $dir/bench_all.log)")
  base="$(ls "$dir"/bench/*.json 2> /dev/null | head -1)"

  # ---- 4. the main job (the default preset on the lego) for each budget, scored on every held-out view
  main_json=""
  for budget in "${budgets[@]}"; do
    run="$dir/main_${budget}s"
    rm -rf "$run" "$run.json" "${run}_eval.json"
    t0=$(now_s)
    log "  main job, $budget s"
    "$nerfcl" train --device "$index" --time-budget "$budget" --out "$run" --run-stats "$run.json" --no-progress \
      > "$run.log" 2>&1
    train_rc=$?
    train_s=$(elapsed "$t0")
    eval_rc=1
    if [ $train_rc -eq 0 ]; then
      "$nerfcl" eval --model "$run" --device "$index" "${eval_extra[@]}" --json "${run}_eval.json" \
        > "${run}_eval.log" 2>&1
      eval_rc=$?
    fi
    [ $train_rc -eq 0 ] && [ $eval_rc -eq 0 ] || failures+=("$stem: main job $budget s (train exit $train_rc, eval exit $eval_rc; $run.log)")
    main_json+="${main_json:+,}
    {\"budget_s\": $budget, \"exit\": $train_rc, \"eval_exit\": $eval_rc, \"wall_s\": $train_s,
     \"run\": $(json_file "$run.json"),
     \"eval\": $(json_file "${run}_eval.json")}"
  done

  # ---- 5. the seed preset (8x256 MLP, coarse + fine) for a fixed number of steps
  run="$dir/seed"
  rm -rf "$run" "$run.json"
  t0=$(now_s)
  log "  seed preset, $seed_steps steps"
  "$nerfcl" train --preset seed --device "$index" --steps "$seed_steps" "${seed_extra[@]}" --out "$run" \
    --run-stats "$run.json" --no-progress > "$run.log" 2>&1
  seed_rc=$?
  seed_s=$(elapsed "$t0")
  [ $seed_rc -eq 0 ] || failures+=("$stem: seed preset (exit $seed_rc; $run.log)")

  # ---- the device's JSON: bench all's keys, then the bundle's
  file="$results/$stem.json"
  {
    if [ -n "$base" ] && [ "$(tail -n 1 "$base")" = "}" ]; then
      sed '$d' "$base"  # bench all's object without its closing brace
      printf ',\n'
    else
      printf '{\n  "device": %s,\n  "bench_all_missing": true,\n' "$(json_string "$name")"
    fi
    cat << EOF
  "bundle": {"mode": $(json_string "$mode"), "version": $(json_string "$(head -n 1 "$here/VERSION" 2> /dev/null)"),
    "host": $(json_string "$(uname -n)"), "os": $(json_string "$os_name"), "kernel": $(json_string "$(uname -r)"),
    "glibc": $(json_string "$glibc"), "icd_vendors": $(json_string "$icd_source"),
    "icd_libraries": $(json_string "$icd_libraries"), "device_index": $index, "started": $(json_string "$started"),
    "device_seconds": $(elapsed "$device_start")},
  "devices_listing": $(json_string "$(cat "$results/devices.txt")"),
  "tests": {"filter": $(json_string "$test_filter"), "exit": $tests_rc, "test_cases": $cases,
    "test_cases_failed": $cases_failed, "assertions": $assertions, "assertions_failed": $assertions_failed,
    "seconds": $tests_s},
  "tune": {"options": $(json_string "${tune_extra[*]}"), "exit": $tune_rc, "seconds": $tune_s},
  "bench_all": {"exit": $bench_rc, "quality_seconds": $quality_seconds, "seconds": $bench_s},
  "main_job": [$main_json],
  "seed": {"steps": $seed_steps, "exit": $seed_rc, "wall_s": $seed_s, "run": $(json_file "$run.json")}
}
EOF
  } > "$file.tmp" && mv "$file.tmp" "$file"
  # bench merge parses it: a file it cannot read is a failure of the run, not a silent table gap.
  if ! "$nerfcl" bench merge "$file" > /dev/null 2> "$dir/merge.log"; then
    failures+=("$stem: the device JSON does not parse ($dir/merge.log)")
  fi
  written+=("$file")
  log "  wrote $file"
done

"$nerfcl" bench merge "${written[@]}" --out "$results/table.md" > /dev/null 2>> "$results/run.log" ||
  failures+=("bench merge of ${written[*]}")
[ -f "$results/table.md" ] && cat "$results/table.md"
log "finished in $(($(date +%s) - start_s)) s; results in $results"
if [ ${#failures[@]} -gt 0 ]; then
  log "FAILED steps:"
  for f in "${failures[@]}"; do log "  $f"; done
  exit 1
fi
exit 0
