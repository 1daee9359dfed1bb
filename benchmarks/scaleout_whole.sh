#!/bin/bash
# Benchmark (issue 17): whole-process scale-out, pyspam expand --quiet --side 128 (N = 16384)
# --t-end T with --np 1, --np 2 and --threads 2 in turn, R rounds; wall time from start to exit
# and the 1-minute load before and after each.   Usage: benchmarks/scaleout_whole.sh T R
# COMPARE=DIR (a worktree of other code with a virtual environment of its own, e.g. `git worktree
# add /tmp/base <commit> && python3 -m venv /tmp/base/.venv && /tmp/base/.venv/bin/pip install -e
# /tmp/base`; PYTHONPATH would give it this checkout's templates) runs each configuration again
# with DIR/.venv/bin/pyspam right after this checkout's, so both meet the same load. CONFIGS="--np_1 --threads_2" (underscores for
# spaces) chooses the configurations.
T=$1; R=$2
PYSPAM=${PYSPAM:-.venv/bin/pyspam}
CONFIGS=${CONFIGS:-"--np_1 --np_2 --threads_2"}
OUT=$(mktemp -d)
for r in $(seq 1 $R); do
  for c in $CONFIGS; do
    cfg=${c//_/ }
    for code in here ${COMPARE:+$COMPARE}; do
      exe=$PYSPAM; [ "$code" != here ] && exe=$code/.venv/bin/pyspam
      l0=$(cut -d' ' -f1 /proc/loadavg)
      s=$(date +%s.%N)
      $exe expand --quiet --side 128 --t-end $T --out $OUT/run --force $cfg \
        > /dev/null 2>$OUT/err || { cat $OUT/err; exit 1; }
      e=$(date +%s.%N)
      l1=$(cut -d' ' -f1 /proc/loadavg)
      echo "T=$T round $r $cfg ${COMPARE:+code $code }wall $(echo "$e - $s" | bc) load $l0->$l1"
    done
  done
done
rm -rf "$OUT"
