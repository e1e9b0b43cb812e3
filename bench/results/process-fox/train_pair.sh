#!/bin/sh
# Two minutes of the default preset on the fox with its shipped poses and with the poses nerfcl process
# recovered; each scored with eval on its held-out photos (the same 5 by name: nerfstudio's split).
cd /work/main
for scene in shipped:../shared/data/captures/fox processed:/tmp/proc/fox_photos; do
  name=${scene%%:*}; data=${scene#*:}
  rm -rf runs/process_fox_$name
  build/nerfcl train --data $data --downscale 8 --time-budget 120 --no-progress --out runs/process_fox_$name > /tmp/proc2/train_$name.log 2>&1
  build/nerfcl eval --model runs/process_fox_$name --json /tmp/proc2/eval_$name.json > /tmp/proc2/eval_$name.log 2>&1
done
echo DONE
