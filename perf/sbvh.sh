#!/usr/bin/env bash
# The spatial-split builder (SBVH, `--variant spatial=0.2`, Embree's
# replication budget) beside strahl's default binned tree and Embree's
# high-quality build (spatial splits, `--embree-high`), in one process:
# build ms, SAH, bytes per triangle and Mrays/s of every mode on the four
# standard sets, both accuracy pairs, 2 threads, 7 interleaved passes.
#
#   perf/sbvh.sh [OUT_DIR] [MESH ...]
#
# Writes OUT_DIR/NAME.md (the whole report of `strahl bench`) per mesh.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-perf/results/sbvh}
shift || true
meshes=("$@")
if [ ${#meshes[@]} -eq 0 ]; then
  meshes=(../shared/meshes/stanford-bunny.obj ../shared/meshes/dabrovic-sponza.obj
          ../shared/meshes/living-room.obj ../shared/meshes/stanford-dragon.obj)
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
  "$strahl" bench "$m" --vs embree --embree-high --accel bvh8 --variant spatial=0.2 \
    --threads 2 --passes 7 --build-passes 3 --idle-wait "${IDLE_WAIT:-60}" | tee "$out/$name.md.tmp"
  mv "$out/$name.md.tmp" "$out/$name.md"
done
