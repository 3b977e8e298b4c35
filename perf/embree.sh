#!/usr/bin/env bash
# strahl against Embree on the benchmark meshes, both accuracy pairs (strahl's
# fast test against Embree's default scene, the watertight test against
# RTC_SCENE_FLAG_ROBUST), 2 threads, 7 interleaved passes, Embree's rays
# converted into its own layouts before the timed region. Waits up to
# IDLE_WAIT seconds per mesh for a quiet machine and prints the load seen.
#
#   perf/embree.sh [OUT_DIR] [MESH ...]
#
# Writes OUT_DIR/NAME.md (the whole report of `strahl bench`) per mesh.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-perf/results/embree}
shift || true
meshes=("$@")
if [ ${#meshes[@]} -eq 0 ]; then
  meshes=(../shared/meshes/stanford-bunny.obj ../shared/meshes/stanford-dragon.obj ../shared/meshes/embree-crown.obj.gz)
fi
strahl=target/release/strahl
[ -x "$strahl" ] || cargo build --release
mkdir -p "$out"
for m in "${meshes[@]}"; do
  if [ ! -f "$m" ]; then
    echo "skip $m: not found (the meshes live in ../shared/meshes)"
    continue
  fi
  name=$(basename "$m"); name=${name%.gz}; name=${name%.obj}
  echo "== $name"
  "$strahl" bench "$m" --vs embree --also bvh8 --threads 2 --passes 7 \
    --idle-wait "${IDLE_WAIT:-120}" | tee "$out/$name.md.tmp"
  mv "$out/$name.md.tmp" "$out/$name.md"
done
