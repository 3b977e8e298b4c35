#!/usr/bin/env bash
# The builder's growth ladder: build time against triangle count, strahl's
# bvh4 (binary SAH build and collapse) against Embree's medium-quality scene
# (and Embree's own SAH tree, rtcBuildBVH over strahl's boxes), all in one
# `strahl bench` process per mesh, interleaved build by build (an untimed
# warm-up round first, then BUILD_PASSES timed rounds; the median is kept).
# Prints one table row per mesh and the fitted exponent k of
# ms ~ c * triangles^k (least squares of ln ms over ln triangles) per
# engine, over the terrain ladder (one family, so that k measures growth,
# not the meshes' shapes) and, where ../shared has them, over the scanned
# meshes. The target for strahl is k <= 1.1.
#
#   perf/build-growth.sh [MESH ...]
#
# Environment: PAIR=fast|watertight (default fast: strahl's fast layout
# against Embree's default scene), BUILD_PASSES (default 2), THREADS (2),
# CLOCK=wall|cpu (default wall; cpu: the process's CPU seconds per build,
# steadier on a shared machine), JSON_OUT=FILE (the bench's build lines).
# Default ladder: builtin:terrain:N for 65,522 to 9,388,178 triangles, then
# the bunny, the dragon and the crown. About 2-3 minutes on 2 cores; the
# 9.4M-triangle mesh needs about 4 GB.
set -euo pipefail
cd "$(dirname "$0")/.."
strahl=${STRAHL:-target/release/strahl}
[ -x "$strahl" ] || cargo build --release
pair=${PAIR:-fast}
passes=${BUILD_PASSES:-2}
threads=${THREADS:-2}
clock=${CLOCK:-wall}
meshes=("$@")
if [ ${#meshes[@]} -eq 0 ]; then
  # 2 (N - 1)^2 triangles: 65,522 / 262,088 / 1,048,352 / 2,359,296 /
  # 4,194,304 / 9,388,178.
  meshes=(builtin:terrain:182 builtin:terrain:363 builtin:terrain:725
    builtin:terrain:1087 builtin:terrain:1449 builtin:terrain:2168)
  for m in ../shared/meshes/stanford-bunny.obj ../shared/meshes/stanford-dragon.obj \
    ../shared/meshes/embree-crown.obj.gz; do
    if [ -f "$m" ]; then meshes+=("$m"); else echo "skip $m: not found" >&2; fi
  done
fi
lines=$(mktemp)
trap 'rm -f "$lines"' EXIT
echo "strahl build growth: pair $pair, $threads threads, $passes timed builds per mesh (median), clock $clock, $(uptime | sed 's/.*load/load/')"
for m in "${meshes[@]}"; do
  "$strahl" bench "$m" --vs embree --pairs "$pair" --threads "$threads" \
    --build-passes "$passes" --clock "$clock" --set primary --mode single \
    --res 16 --passes 1 --json | grep '"passes_ms"' >> "$lines"
  echo "  done $m ($(uptime | sed 's/.*load average: //'))" >&2
done
if [ -n "${JSON_OUT:-}" ]; then cp "$lines" "$JSON_OUT"; fi
# One row per mesh: strahl bvh4, Embree's scene, Embree's rtcBuildBVH tree.
awk '
  function field(s, k,   r) {
    if (match(s, "\"" k "\":(\"[^\"]*\"|[-0-9.eE+]+|null)")) {
      r = substr(s, RSTART + length(k) + 3, RLENGTH - length(k) - 3)
      gsub("\"", "", r); return r
    }
    return ""
  }
  {
    mesh = field($0, "mesh"); accel = field($0, "accel")
    if (!(mesh in tris)) { order[++nm] = mesh; tris[mesh] = field($0, "triangles") + 0 }
    ms = field($0, "build_ms") + 0
    if (accel == "bvh4") { s[mesh] = ms; sah[mesh] = field($0, "sah_cost") }
    else if (accel == "embree") e[mesh] = ms
    else if (accel ~ /^rtcBuildBVH/) { t[mesh] = ms; tsah[mesh] = field($0, "sah_cost") }
  }
  function fit(name, sel, arr,   i, m, n, x, y, sx, sy, sxx, sxy) {
    n = 0; sx = sy = sxx = sxy = 0
    for (i = 1; i <= nm; i++) {
      m = order[i]
      if ((sel == "terrain") != (m ~ /^terrain/) || !(m in arr) || arr[m] <= 0) continue
      x = log(tris[m]); y = log(arr[m]); n++
      sx += x; sy += y; sxx += x * x; sxy += x * y
    }
    if (n < 2) return "-"
    return sprintf("%.3f (%d meshes)", (n * sxy - sx * sy) / (n * sxx - sx * sx), n)
  }
  END {
    printf "\n| mesh | triangles | strahl bvh4 ms | Mtris/s | embree ms | embree / strahl | rtcBuildBVH ms | SAH strahl | SAH rtcBuildBVH |\n"
    printf "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n"
    for (i = 1; i <= nm; i++) {
      m = order[i]
      printf "| %s | %d | %.1f | %.2f | %.1f | %.2f | %.1f | %s | %s |\n", m, tris[m], s[m],
        tris[m] / s[m] / 1e3, e[m], e[m] / s[m], t[m], sah[m], tsah[m]
    }
    printf "\nfitted exponent k of ms ~ triangles^k (least squares of ln ms over ln triangles):\n"
    printf "| meshes | strahl bvh4 | embree | rtcBuildBVH |\n| --- | ---: | ---: | ---: |\n"
    printf "| terrain ladder | %s | %s | %s |\n", fit("s", "terrain", s), fit("e", "terrain", e), fit("t", "terrain", t)
    printf "| scanned meshes | %s | %s | %s |\n", fit("s", "scan", s), fit("e", "scan", e), fit("t", "scan", t)
  }
' "$lines"
