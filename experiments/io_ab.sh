#!/bin/bash
# I/O of two collide binaries side by side on rush-100k-0.7: the whole process reading and
# writing the final state (hyperfine -N), the course form against the run's own wall time,
# the text trace to /dev/shm against no trace, and the disk's floor (dd with fsync).
#   experiments/io_ab.sh OLD_BINARY NEW_BINARY [WORKDIR]
# Needs hyperfine. Run it with nothing else running; it prints what the host steals.
set -euo pipefail
B=${1:?old binary}; N=${2:?new binary}; W=${3:-/tmp/collide-io-ab}
mkdir -p "$W"
[ -f "$W/r7-0.in" ] || "$N" gen --preset rush-100k-0.7 --steps 0 --out "$W/r7-0.in"
[ -f "$W/r7.in" ] || "$N" gen --preset rush-100k-0.7 --out "$W/r7.in"
steal() { awk '/^cpu /{print $9}' /proc/stat; }
echo "== machine"; lscpu | grep 'Model name' || true; nproc; date -u
s0=$(steal)
echo "== whole process, 0 steps: read + write the final state"
for d in "$W" /dev/shm; do
  hyperfine -N -w 3 -r 40 "$B run $W/r7-0.in -q --out $d/io-ab-old.txt" \
    "$N run $W/r7-0.in -q --out $d/io-ab-new.txt" 2>&1 | grep -E "Time|Range|faster"
done
echo "== course form, 100 steps, > /dev/null, and the run's own wall time (5 pairs)"
for _ in 1 2 3 4 5; do
  for b in "$B" "$N"; do
    s=$( { /usr/bin/time -f "%e" "$b" "$W/r7.in" 2 > /dev/null; } 2>&1 )
    w=$("$b" run "$W/r7.in" -t 2 | awk '/wall time/ {print $3}')
    echo "$b: course $s s, run wall $w s"
  done
done
echo "== text trace to /dev/shm, 100 steps, 5 pairs (without, with)"
for _ in 1 2 3 4 5; do
  for b in "$B" "$N"; do
    a=$( { /usr/bin/time -f "%e" "$b" run "$W/r7.in" -t 2 -q --out /dev/shm/io-ab.txt; } 2>&1 | tail -1)
    t=$( { /usr/bin/time -f "%e" "$b" run "$W/r7.in" -t 2 -q --out /dev/shm/io-ab.txt --trace /dev/shm/io-ab-trace.txt; } 2>&1 | tail -1)
    echo "$b: without $a s, with trace $t s"
    rm -f /dev/shm/io-ab-trace.txt
  done
done
echo "== disk floor: dd of the final state's size with fsync, 5 runs"
size=$(stat -c %s "$W/io-ab-new.txt")
head -c "$size" /dev/urandom > "$W/dd.bin"
for _ in 1 2 3 4 5; do dd if="$W/dd.bin" of="$W/dd.out" bs=1M conv=fsync 2>&1 | tail -1; done
rm -f "$W/dd.bin" "$W/dd.out" /dev/shm/io-ab*.txt
echo "== stolen CPU time during the script: $(( $(steal) - s0 )) ticks"
