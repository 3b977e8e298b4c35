#!/usr/bin/env bash
# strahl's renderer against the programs a user would otherwise run (issue 16):
#
#  1. the card: scenes/card.toml against the business-card ray tracer it
#     reproduces (../shared/reference/card.cpp, g++ -O3 -march=native, one
#     thread): equal samples (64 random per pixel) and equal error (the
#     cheapest strahl sampler and spp whose RMSE against a 1024-spp strahl
#     reference is at most card.cpp's; the samplers jitter, hammersley,
#     sobol, and sobol under variance allocation);
#  2. Whitted: scenes/whitted-pov.toml against its POV-Ray 3.7 twin
#     perf/whitted.pov at 1024 x 768, depth 8, +A0.1 +AM2 +R3, threads equal;
#  3. the bunny: scenes/bunny-mitsuba.toml against the same scene in Mitsuba 3
#     (perf/bunny_mitsuba.py), variants llvm_ad_rgb and scalar_rgb, threads
#     equal.
#
#   perf/render.sh [OUT_DIR] [ROUNDS]
#   RENDER_PARTS=card,whitted,bunny perf/render.sh ...   (a subset; default all)
#
# Each time is the best of ROUNDS (default 3), wall seconds of the whole
# process for card.cpp, strahl and POV-Ray, the render call for Mitsuba and
# strahl's render (both without the scene load and BVH build) in the bunny
# rows; the programs alternate within a round. A program that cannot be had
# (no g++, no card.cpp, no povray and no apt-get, no mitsuba and no pip, no
# LLVM for Dr.Jit) is skipped with the reason printed. The table goes to
# perf/results/render.md (a subset of the parts to render-PARTS.md), and a
# copy named by the date; not run by CI.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-target/render-perf}
rounds=${2:-3}
mkdir -p "$out" perf/results
strahl=target/release/strahl
[ -x "$strahl" ] || cargo build --release
threads_max=$(nproc)
cpu=$(grep -m1 "model name" /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')
table="$out/table.md"
: > "$table"
load0=$(cut -d' ' -f1-3 /proc/loadavg)

now() { date +%s.%N; }
wall() { local s e; s=$(now); "$@" > /dev/null 2>&1; e=$(now); printf '%.3f\n' "$(echo "$e - $s" | bc)"; }
best() { printf '%s\n' "$@" | sort -g | head -1; }
ratio() { printf '%.2f\n' "$(echo "scale=4; $1 / $2" | bc)"; }
skip() { echo "render.sh: skipping $1: $2" >&2; echo "| $1 | skipped: $2 | | | | | |" >> "$table"; }
row() { echo "| $1 | $2 | $3 | $4 | $5 | $6 | $7 |" >> "$table"; }
rmse() { "$strahl" imgdiff "$1" "$2" | sed -n 's/^RMSE \([0-9.]*\).*/\1/p'; }
strahl_render() { "$strahl" render "$@" | sed -n 's/.*render \([0-9.]*\) s.*/\1/p'; }
le() { [ "$(echo "$1 <= $2" | bc)" = 1 ]; }
parts=${RENDER_PARTS:-card,whitted,bunny}
want() { [[ ",$parts," == *",$1,"* ]]; }

# -- 1. the card ---------------------------------------------------------------
card_src=../shared/reference/card.cpp
if ! want card; then
  :
elif ! command -v g++ > /dev/null; then
  skip "card" "no g++"
elif [ ! -f "$card_src" ]; then
  skip "card" "$card_src not found"
else
  g++ -O3 -march=native -o "$out/card" "$card_src"
  ref="$out/card-reference-1024.png"
  [ -f "$ref" ] || "$strahl" render scenes/card.toml --spp 1024 --sampler jitter --seed 12345 -o "$ref" > /dev/null
  tc=(); t1=(); t2=()
  for _ in $(seq "$rounds"); do
    s=$(now); "$out/card" > "$out/card.ppm"; e=$(now); tc+=("$(printf '%.3f' "$(echo "$e - $s" | bc)")")
    t1+=("$(wall "$strahl" render scenes/card.toml --threads 1 -o "$out/card-64-1t.png")")
    t2+=("$(wall "$strahl" render scenes/card.toml --threads 2 -o "$out/card-64-2t.png")")
  done
  card=$(best "${tc[@]}"); one=$(best "${t1[@]}"); two=$(best "${t2[@]}")
  e_card=$(rmse "$out/card.ppm" "$ref")
  e_strahl=$(rmse "$out/card-64-2t.png" "$ref")
  echo "card.cpp ${card} s (RMSE $e_card); strahl 64 random spp: 1 thread ${one} s, 2 threads ${two} s (RMSE $e_strahl)"
  row "card, 64 random spp, 512 x 512" "1 / 1" "card.cpp ${card} s, RMSE ${e_card}" "strahl ${one} s" "$(ratio "$card" "$one")x" ">= 10x (2 threads)" "-"
  r2=$(ratio "$card" "$two")
  row "card, 64 random spp, 512 x 512" "1 / 2" "card.cpp ${card} s, RMSE ${e_card}" "strahl ${two} s, RMSE ${e_strahl}" "${r2}x" ">= 10x" "$(le 10 "$r2" && echo yes || echo no)"
  # Equal error: the cheapest (sampler, spp) at or below card.cpp's RMSE, 2 threads.
  eq_best=""; eq_time=""; eq_err=""
  # (sobol+variance: the Sobol sampler under variance allocation, spp on
  # average)
  for sampler in jitter hammersley sobol sobol+variance; do
    case $sampler in
      *+variance) spps="6 7 8 9 10 11 12 14 16 20 24"; args=(--sampler "${sampler%+variance}" --allocation variance) ;;
      *) spps="8 12 16 18 20 22 24 28 32 40 48 64"; args=(--sampler "$sampler") ;;
    esac
    for spp in $spps; do
      img="$out/card-$sampler-$spp.png"
      ts=()
      for _ in $(seq "$rounds"); do
        ts+=("$(wall "$strahl" render scenes/card.toml --threads 2 "${args[@]}" --spp "$spp" -o "$img")")
      done
      t=$(best "${ts[@]}"); err=$(rmse "$img" "$ref")
      echo "  strahl $sampler $spp spp: ${t} s, RMSE $err"
      if le "$err" "$e_card"; then
        if [ -z "$eq_time" ] || le "$t" "$eq_time"; then
          eq_best="$sampler $spp spp"; eq_time=$t; eq_err=$err
        fi
        break
      fi
    done
  done
  if [ -n "$eq_time" ]; then
    r=$(ratio "$card" "$eq_time")
    row "card at equal error (RMSE vs 1024 spp)" "1 / 2" "card.cpp ${card} s, RMSE ${e_card}" "strahl ${eq_best} ${eq_time} s, RMSE ${eq_err}" "${r}x" ">= 25x" "$(le 25 "$r" && echo yes || echo no)"
  else
    row "card at equal error (RMSE vs 1024 spp)" "1 / 2" "card.cpp ${card} s, RMSE ${e_card}" "no tried sampler reached it" "-" ">= 25x" "no"
  fi
fi

# -- 2. Whitted against POV-Ray ------------------------------------------------
if want whitted && ! command -v povray > /dev/null && command -v apt-get > /dev/null && [ "$(id -u)" = 0 ]; then
  apt-get install -y povray > "$out/apt-povray.log" 2>&1 || true
fi
if ! want whitted; then
  :
elif ! command -v povray > /dev/null; then
  skip "Whitted vs POV-Ray" "povray not installed and not installable here (apt-get install povray)"
else
  for th in 1 2; do
    [ "$th" -le "$threads_max" ] || continue
    tp=(); ts=()
    for _ in $(seq "$rounds"); do
      s=$(now)
      povray +Iperf/whitted.pov +O"$out/whitted-pov.png" +W1024 +H768 +A0.1 +AM2 +R3 +WT"$th" -D +FN > "$out/povray.log" 2>&1
      e=$(now); tp+=("$(printf '%.3f' "$(echo "$e - $s" | bc)")")
      ts+=("$(wall "$strahl" render scenes/whitted-pov.toml --threads "$th" -o "$out/whitted-strahl.png")")
    done
    pov=$(best "${tp[@]}"); st=$(best "${ts[@]}"); r=$(ratio "$pov" "$st")
    # POV-Ray's rays per image pixel: its "Pixels" (the corners it traced)
    # and "Samples" (the subdivisions') over 1024 x 768, counted as strahl
    # counts its primary rays (corners included).
    pstat=$(tr '\r' '\n' < "$out/povray.log" | grep 'Smpls/Pxl' | tail -1)
    ppix=$(echo "$pstat" | sed -n 's/.*Pixels: *\([0-9]*\).*/\1/p')
    psmp=$(echo "$pstat" | sed -n 's/.*Samples: *\([0-9]*\).*/\1/p')
    pspp=$(echo "scale=2; ($ppix + $psmp) / (1024 * 768)" | bc)
    sspp=$("$strahl" render scenes/whitted-pov.toml --threads "$th" -o "$out/whitted-strahl.png" | sed -n 's/.*: \([0-9.]*\) primary rays per pixel.*/\1/p')
    echo "Whitted, $th thread(s): POV-Ray ${pov} s (${pspp} rays/pixel), strahl ${st} s (${sspp} primary rays/pixel)"
    row "Whitted 1024 x 768, depth 8, +A0.1 +AM2 +R3" "$th / $th" "POV-Ray ${pov} s, ${pspp} rays/px" "strahl ${st} s, ${sspp} rays/px" "${r}x" ">= 10x" "$(le 10 "$r" && echo yes || echo no)"
    # The same scene at threshold 0.5 (fewer rays), for reference.
    te=()
    for _ in $(seq "$rounds"); do
      te+=("$(wall "$strahl" render scenes/whitted-pov.toml --threads "$th" --adaptive-threshold 0.5 -o "$out/whitted-strahl-05.png")")
    done
    st5=$(best "${te[@]}"); r5=$(ratio "$pov" "$st5")
    sspp5=$("$strahl" render scenes/whitted-pov.toml --threads "$th" --adaptive-threshold 0.5 -o "$out/whitted-strahl-05.png" | sed -n 's/.*: \([0-9.]*\) primary rays per pixel.*/\1/p')
    row "Whitted, strahl at threshold 0.5" "$th / $th" "POV-Ray ${pov} s, ${pspp} rays/px" "strahl ${st5} s, ${sspp5} rays/px" "${r5}x" "(reference)" "-"
  done
fi

# -- 3. the bunny against Mitsuba 3 --------------------------------------------
mesh=../shared/meshes/stanford-bunny.obj
have_mitsuba() { python3 -c "import mitsuba" > /dev/null 2>&1; }
if want bunny && ! have_mitsuba && command -v pip > /dev/null; then
  pip install -q mitsuba > "$out/pip-mitsuba.log" 2>&1 || true
fi
if ! want bunny; then
  :
elif [ ! -f "$mesh" ]; then
  skip "bunny vs Mitsuba 3" "$mesh not found"
elif ! have_mitsuba; then
  skip "bunny vs Mitsuba 3" "python3 cannot import mitsuba (pip install mitsuba)"
else
  # Dr.Jit's LLVM backend needs a libLLVM it can compile with (LLVM 15
  # fails on fminimum): the newest one installed, unless one is set.
  if [ -z "${DRJIT_LIBLLVM_PATH:-}" ]; then
    llvm=$(ls /lib/x86_64-linux-gnu/libLLVM-*.so /usr/lib/x86_64-linux-gnu/libLLVM-*.so 2> /dev/null | sort -V | tail -1 || true)
    [ -n "$llvm" ] && export DRJIT_LIBLLVM_PATH=$llvm
  fi
  for th in 1 2; do
    [ "$th" -le "$threads_max" ] || continue
    ts=()
    for _ in $(seq "$rounds"); do
      ts+=("$(strahl_render scenes/bunny-mitsuba.toml --threads "$th" -o "$out/bunny-strahl.png")")
    done
    st=$(best "${ts[@]}")
    for variant in llvm_ad_rgb scalar_rgb; do
      log="$out/mitsuba-$variant-$th.log"
      if ! python3 perf/bunny_mitsuba.py "$variant" "$th" "$out/bunny-$variant.exr" "$rounds" > "$log" 2>&1; then
        skip "bunny vs Mitsuba $variant, $th thread(s)" "the render failed ($(grep -m1 -iE "error|exception" "$log" | cut -c1-80))"
        continue
      fi
      mt=$(best $(sed -n 's/^render \([0-9.]*\)$/\1/p' "$log"))
      r=$(ratio "$mt" "$st")
      if [ "$variant" = llvm_ad_rgb ]; then target=">= 1x"; need=1; else target=">= 2x"; need=2; fi
      echo "bunny, $th thread(s): Mitsuba $variant ${mt} s, strahl ${st} s"
      row "bunny 1024 x 1024, 16 spp, direct" "$th / $th" "Mitsuba $variant ${mt} s" "strahl ${st} s" "${r}x" "$target" "$(le "$need" "$r" && echo yes || echo no)"
    done
  done
fi

# A subset of the parts does not replace the whole table: its own file.
if [ "$parts" = card,whitted,bunny ]; then result=perf/results/render.md; else result="perf/results/render-${parts//,/-}.md"; fi
{
  echo "# perf/render.sh, $(date -u +%Y-%m-%dT%H:%MZ), parts $parts"
  echo
  echo "$cpu, $threads_max cores; load average before ${load0}, after $(cut -d' ' -f1-3 /proc/loadavg); best of $rounds; strahl $(git rev-parse --short HEAD 2> /dev/null || echo '?')."
  echo "Threads: other program / strahl. Ratio: the other program's time over strahl's."
  echo
  echo "| work | threads | other program | strahl | ratio | target | met |"
  echo "|---|---|---|---|---|---|---|"
  cat "$table"
} > "$result"
cp "$result" "${result%.md}-$(date -u +%Y%m%d-%H%M).md"
cat "$result"
