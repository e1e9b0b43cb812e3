#!/bin/sh
# The lean build against the full build on PoCL, in one run, alternating: bench step (the default preset)
# and bench gemm (the step's GEMMs at 16 384 rows), twice each, nothing else running.
set -e
cd /work/main
out=${1:-/tmp/lvf}
for round in 1 2; do
  for build in build BUNDLE; do
    name=$( [ $build = build ] && echo full || echo lean )
    $( [ $build = build ] && echo build/nerfcl || echo $build/bin/nerfcl ) bench step --preset cpu-hash-skip --steps 20 --warmup 3 --json $out/step_${name}_$round.json > $out/step_${name}_$round.txt 2>&1
    $( [ $build = build ] && echo build/nerfcl || echo $build/bin/nerfcl ) bench gemm --rows 16384 --no-untuned --no-openblas --target-time 0.3 --json $out/gemm_${name}_$round.json > $out/gemm_${name}_$round.txt 2>&1
  done
done
echo DONE
