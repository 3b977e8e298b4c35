#!/usr/bin/env bash
# End to end on Slurm (CI calls it, as root): install slurm-wlm and munge
# where absent, start a one-node cluster on this machine (local.sh), submit
# the card in 4 shards at a reduced size with render.sh --wait, and check
# the merged image against the render in one process, bit for bit (PNG and
# PFM). The daemons it started are stopped however it ends. Where Slurm
# cannot start, it says why and fails.
set -euo pipefail
cd "$(dirname "$0")/../.."
strahl=${STRAHL:-$PWD/target/release/strahl}
[ -x "$strahl" ] || { echo "slurm test: no $strahl (cargo build --release first)"; exit 1; }
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  echo "slurm test: apt-get install slurm-wlm munge"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null
fi
work=$(mktemp -d /tmp/strahl-slurm.XXXXXX)
trap 'perf/slurm/local.sh stop "$work/cluster" || true' EXIT
if ! perf/slurm/local.sh start "$work/cluster"; then
  echo "slurm test: FAILED: Slurm could not start here (see above and $work/cluster/*.log)"
  exit 1
fi
export SLURM_CONF="$work/cluster/slurm.conf"
size=(--width 96 --height 96 --spp 4)
"$strahl" render builtin:card "${size[@]}" --threads 2 -o "$work/one.png" --hdr "$work/one.pfm" >/dev/null
timeout 300 perf/slurm/render.sh --wait --cpus 1 --strahl "$strahl" builtin:card 4 "$work/card.png" -- "${size[@]}"
cmp "$work/one.png" "$work/card.png"
cmp "$work/one.pfm" "$work/card.pfm"
echo "slurm test: the merged image of 4 shards equals the render in one process bit for bit (PNG and PFM)"
rm -rf "$work/card.parts" "$work"/*.png "$work"/*.pfm
