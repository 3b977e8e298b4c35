#!/usr/bin/env bash
# strahl's scenes/card.toml against the business-card ray tracer it reproduces
# (../shared/reference/card.cpp): run time at 1 and 2 threads, interleaved,
# best of ROUNDS; and the RMSE (8-bit units) of both images against a
# high-sample strahl reference (both are noisy: each is compared with the
# reference, and with each other).
#
#   perf/card.sh [OUT_DIR] [ROUNDS] [REFERENCE_SPP]
#
# Needs g++ and a release build (cargo build --release). The reference render
# (1024 spp by default) takes about a minute on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-target/card}
rounds=${2:-3}
ref_spp=${3:-1024}
mkdir -p "$out"
strahl=target/release/strahl
[ -x "$strahl" ] || cargo build --release
src=../shared/reference/card.cpp
[ -f "$src" ] || { echo "card.sh: $src not found" >&2; exit 1; }
g++ -O3 -march=native -o "$out/card" "$src"

best() { sort -g | head -1; }
t_card=(); t1=(); t2=()
for r in $(seq "$rounds"); do
  s=$(date +%s.%N); "$out/card" > "$out/card.ppm"; e=$(date +%s.%N)
  t_card+=("$(echo "$e - $s" | bc)")
  t1+=("$("$strahl" render builtin:card --threads 1 -o "$out/strahl-1t.png" | sed -n 's/.*render \([0-9.]*\) s.*/\1/p')")
  t2+=("$("$strahl" render builtin:card --threads 2 -o "$out/strahl-2t.png" | sed -n 's/.*render \([0-9.]*\) s.*/\1/p')")
done
card=$(printf '%s\n' "${t_card[@]}" | best)
one=$(printf '%s\n' "${t1[@]}" | best)
two=$(printf '%s\n' "${t2[@]}" | best)
echo "card.cpp (1 thread, g++ -O3 -march=native): ${card} s   [runs: ${t_card[*]}]"
echo "strahl, 1 thread:  ${one} s  ($(echo "scale=2; $card / $one" | bc)x card)   [runs: ${t1[*]}]"
echo "strahl, 2 threads: ${two} s  ($(echo "scale=2; $card / $two" | bc)x card)   [runs: ${t2[*]}]"

if [ ! -f "$out/reference-$ref_spp.png" ]; then
  "$strahl" render builtin:card --spp "$ref_spp" --seed 12345 -o "$out/reference-$ref_spp.png" >/dev/null
fi
echo "card.cpp   vs the ${ref_spp}-spp reference: $("$strahl" imgdiff "$out/card.ppm" "$out/reference-$ref_spp.png")"
echo "strahl     vs the ${ref_spp}-spp reference: $("$strahl" imgdiff "$out/strahl-1t.png" "$out/reference-$ref_spp.png")"
echo "card.cpp   vs strahl:                 $("$strahl" imgdiff "$out/card.ppm" "$out/strahl-1t.png")"
echo "strahl 1 thread vs 2 threads:         $("$strahl" imgdiff "$out/strahl-1t.png" "$out/strahl-2t.png")"
