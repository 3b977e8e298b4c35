#!/usr/bin/env bash
# Render a scene on Slurm in N shards and merge them:
#
#   perf/slurm/render.sh [--wait] [--cpus N] [--strahl PATH] SCENE N OUT [-- RENDER-OPTIONS...]
#
# submits an array job (sbatch --array=0-(N-1)), one
# `strahl render SCENE --shard $SLURM_ARRAY_TASK_ID/N --threads CPUS` per
# task writing OUT.parts/part-K.strahl, and a merge job with
# --dependency=afterok on the array that writes OUT (a .png; the linear
# radiance beside it as OUT's .pfm). Prints the job ids and where the image
# will be. With --wait it waits for the merge and prints the image's path
# and the total and per-shard times (from sacct; where the cluster keeps
# no accounting, from sacct --completion, the job completion log, and the
# shards' own logs). RENDER-OPTIONS (--width, --spp, --filter, ...) go to
# every shard. OUT's directory must be on a file system the nodes share.
set -euo pipefail
wait=0
cpus=${CPUS:-2}
strahl=${STRAHL:-}
while [ $# -gt 0 ]; do
  case "$1" in
    --wait) wait=1; shift ;;
    --cpus) cpus=$2; shift 2 ;;
    --strahl) strahl=$2; shift 2 ;;
    *) break ;;
  esac
done
if [ $# -lt 3 ]; then
  sed -n '2,16p' "$0" >&2
  exit 2
fi
scene=$1 n=$2 out=$3
shift 3
[ "${1:-}" = "--" ] && shift
case "$n" in ''|*[!0-9]*) echo "render.sh: N must be a number >= 1, not '$n'" >&2; exit 2 ;; esac
[ "$n" -ge 1 ] || { echo "render.sh: N must be at least 1" >&2; exit 2; }
case "$out" in *.png) ;; *) echo "render.sh: OUT must be a .png ($out)" >&2; exit 2 ;; esac
if [ -z "$strahl" ]; then
  strahl=$(command -v strahl || true)
  [ -n "$strahl" ] || strahl="$(cd "$(dirname "$0")/../.." && pwd)/target/release/strahl"
fi
[ -x "$strahl" ] || { echo "render.sh: no strahl binary at $strahl (build it or pass --strahl)" >&2; exit 2; }
abs() { case "$1" in /*) echo "$1" ;; builtin:*) echo "$1" ;; *) echo "$PWD/$1" ;; esac; }
strahl=$(abs "$strahl")
scene=$(abs "$scene")
out=$(abs "$out")
parts="${out%.png}.parts"
logs="$parts/logs"
mkdir -p "$logs"
# Stale parts of an earlier split would not merge: this run's N only.
rm -f "$parts"/part-*.strahl
q() { printf '%q' "$1"; }              # one word, shell-quoted
qs() { local a; for a in "$@"; do printf '%q ' "$a"; done; }
opts=$(qs "$@")
array=$(sbatch --parsable --job-name=strahl-shard --array=0-$((n - 1)) \
  --cpus-per-task="$cpus" --output="$logs/shard-%a.log" \
  --wrap="exec $(q "$strahl") render $(q "$scene") --shard \$SLURM_ARRAY_TASK_ID/$n --threads $cpus -o $(q "$parts")/part-\$SLURM_ARRAY_TASK_ID.strahl $opts")
array=${array%%;*}
partlist=""
for ((k = 0; k < n; k++)); do partlist+="$(q "$parts/part-$k.strahl") "; done
# A failed shard cancels the merge (instead of leaving it pending forever).
merge=$(sbatch --parsable --job-name=strahl-merge --dependency=afterok:"$array" \
  --kill-on-invalid-dep=yes \
  --cpus-per-task=1 --output="$logs/merge.log" \
  --wrap="exec $(q "$strahl") merge $partlist -o $(q "$out") --hdr $(q "${out%.png}.pfm")")
merge=${merge%%;*}
echo "array job $array ($n shards of $scene, $cpus CPUs each), merge job $merge"
echo "image: $out (linear: ${out%.png}.pfm; parts and logs: $parts)"
[ "$wait" = 1 ] || exit 0

# Wait for the merge job to leave the queue.
while squeue -h -j "$merge" 2>/dev/null | grep -q .; do sleep 1; done
# sacct: the accounting database where there is one, else the job
# completion log (sacct --completion, jobcomp/filetxt).
acct() {
  sacct -n -P -X -j "$1" -o "$2" 2>/dev/null | grep . ||
    sacct -c -n -P -j "$1" -o "$2" 2>/dev/null | grep . || true
}
state=$(acct "$merge" state | head -1)
if [ ! -s "$out" ]; then
  echo "render.sh: the merge job $merge ended (${state:-state unknown}) without $out; see $logs" >&2
  tail -n 5 "$logs"/*.log >&2 || true
  exit 1
fi
secs() { # [D-]HH:MM:SS or MM:SS to seconds
  awk -F'[-:]' '{ if (NF == 4) print $1*86400+$2*3600+$3*60+$4; else if (NF == 3) print $1*3600+$2*60+$3; else print $1*60+$2 }' <<<"$1"
}
epoch() { date -d "$1" +%s 2>/dev/null || echo 0; }
echo "merged image: $out"
first=""
last=""
for ((k = 0; k < n; k++)); do
  log="$logs/shard-$k.log"
  render=$(sed -n 's/.*render \([0-9.]*\) s.*/\1/p' "$log" 2>/dev/null | head -1)
  echo "shard $k/$n: render ${render:-?} s (strahl's own timing; $log)"
done
mt=$(sed -n 's/^time: \(.*\)/\1/p' "$logs/merge.log" 2>/dev/null | head -1)
echo "merge: ${mt:-?} (strahl's own timing; $logs/merge.log)"
# Start and end of every job (the array's tasks and the merge), from sacct;
# without an accounting database `sacct --completion` names the tasks by
# their own job ids only, so they are read from the completion log itself.
compfile=$(scontrol show config 2>/dev/null | sed -n 's/^JobCompLoc *= *//p')
storage=$(scontrol show config 2>/dev/null | sed -n 's/^AccountingStorageType *= *//p')
if [ "$storage" = "accounting_storage/none" ] && [ -r "$compfile" ]; then
  echo "(no accounting database: times from the job completion log $compfile, as sacct --completion reads it)"
  rows=$(awk -v a="$array" -v m="$merge" '{
      delete f
      for (i = 1; i <= NF; i++) { split($i, kv, "="); f[kv[1]] = substr($i, length(kv[1]) + 2) }
      if (f["ArrayJobId"] == a) id = a "_" f["ArrayTaskId"]; else if (f["JobId"] == m) id = m; else next
      print id "|" f["Name"] "|" f["StartTime"] "|" f["EndTime"] "|-"
    }' "$compfile" | sort -t'|' -k3,3 -k1,1)
else
  rows=$( { acct "$array" jobid,jobname,start,end,elapsed; acct "$merge" jobid,jobname,start,end,elapsed; } | sort -u)
fi
while IFS='|' read -r id name start end elapsed; do
  [ -n "$id" ] || continue
  s=$(epoch "$start") e=$(epoch "$end")
  echo "job $id ($name): $start to $end, $((e - s)) s"
  if [ "$s" -gt 0 ] && { [ -z "$first" ] || [ "$s" -lt "$first" ]; }; then first=$s; fi
  if [ -z "$last" ] || [ "$e" -gt "$last" ]; then last=$e; fi
done <<<"$rows"
if [ -n "$first" ] && [ -n "$last" ]; then
  echo "total (first shard's start to the merge's end, 1 s resolution): $((last - first)) s"
fi
