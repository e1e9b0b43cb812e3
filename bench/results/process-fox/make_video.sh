#!/bin/sh
# The fox's 50 photos as a 150-frame video: each photo is shown for 3 frames, the first and the last
# blurred (ffmpeg's gblur, sigma 4), so keeping 50 frames must pick the middle, sharp one of each window.
set -e
src=../shared/data/captures/fox/images
out=${1:-/tmp/foxvideo}
mkdir -p "$out/seq"
i=0
for photo in $(ls "$src" | sort); do
  a=$(printf %03d $((3 * i))); b=$(printf %03d $((3 * i + 1))); c=$(printf %03d $((3 * i + 2)))
  ffmpeg -nostdin -v error -y -i "$src/$photo" -vf gblur=sigma=4 "$out/seq/f_$a.png"
  ffmpeg -nostdin -v error -y -i "$src/$photo" "$out/seq/f_$b.png"
  cp "$out/seq/f_$a.png" "$out/seq/f_$c.png"
  i=$((i + 1))
done
ffmpeg -nostdin -v error -y -framerate 30 -i "$out/seq/f_%03d.png" -c:v libx264 -crf 16 -pix_fmt yuv420p "$out/fox.mp4"
