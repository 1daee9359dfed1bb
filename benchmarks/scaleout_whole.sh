#!/bin/bash
# Benchmark (issue 17): whole-process scale-out, pyspam expand --quiet --side 128 (N = 16384)
# --t-end T with --np 1, --np 2 and --threads 2 in turn, R rounds; wall time from start to exit
# and the 1-minute load before and after each.   Usage: benchmarks/scaleout_whole.sh T R
T=$1; R=$2
PYSPAM=${PYSPAM:-.venv/bin/pyspam}
OUT=$(mktemp -d)
for r in $(seq 1 $R); do
  for cfg in "--np 1" "--np 2" "--threads 2"; do
    l0=$(cut -d' ' -f1 /proc/loadavg)
    s=$(date +%s.%N)
    $PYSPAM expand --quiet --side 128 --t-end $T --out $OUT/run --force > /dev/null 2>$OUT/err $cfg || { cat $OUT/err; exit 1; }
    e=$(date +%s.%N)
    l1=$(cut -d' ' -f1 /proc/loadavg)
    echo "T=$T round $r $cfg wall $(echo "$e - $s" | bc) load $l0->$l1"
  done
done
rm -rf "$OUT"
