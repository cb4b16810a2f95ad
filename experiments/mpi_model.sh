#!/usr/bin/env bash
# The MPI communication model of notes/mpi.md, for two scene families and three networks:
#   experiments/mpi_model.sh [OUT]       (default notes/results/mpi-model)
# Measured here (2026-12-16, Intel Xeon @ 2.00GHz, 2 vCPUs, Open MPI 4.1.4 shared memory):
#   alpha 0.65 us, beta 0.192 ns/B, 8-byte all-reduce 1.0 us   (examples/mpi_pingpong.rs)
#   726 / 175 ns per disc-step at one thread, 105 / 11.3 passes per step  (100k-0.9 / 100k-0.7)
#   active share of an edge row per exchange 0.05 / 0.1, imbalance 1.07 / 1.03 and the share of
#   the step spent waiting on a neighbour 0.22 / 0.06     (mpi 2 x 1 --stats, per rank)
# Assumed for a cluster: InfiniBand-class alpha 1.5 us, beta 0.1 ns/B (10 GB/s), all-reduce
# 2 us x log2 P; 10 GbE alpha 25 us, beta 0.8 ns/B, all-reduce 50 us x log2 P.
set -euo pipefail
cd "$(dirname "$0")/.."
O=${1:-notes/results/mpi-model}
mkdir -p "$O"
rm -f "$O/model.csv"
M="python3 experiments/comm_model.py"
dense="--disc-ns 726 --passes 105 --active 0.05 --imbalance 1.07 --sync 0.22 --density 0.9 --radius 34"
sparse="--disc-ns 175 --passes 11.3 --active 0.1 --imbalance 1.03 --sync 0.06 --density 0.7 --radius 30"
shared="--alpha-us 0.65 --beta-ns 0.192 --reduce-us 1.0"
ib="--alpha-us 1.5 --beta-ns 0.1 --reduce-us 2.0"
eth="--alpha-us 25 --beta-ns 0.8 --reduce-us 50"
for fam in dense sparse; do
  for net in shared ib eth; do
    $M ${!fam} ${!net} --label "$fam $net" --csv "$O/model.csv" > "$O/$fam-$net.md"
  done
done
python3 - "$O" <<'PY'
import csv, sys
o = sys.argv[1]
rows = list(csv.DictReader(open(f"{o}/model.csv")))
for kind in ("strong", "weak"):
    with open(f"{o}/{kind}.csv", "w") as f:
        f.write("series,ranks,speedup,efficiency\n")
        for r in rows:
            if r["series"].startswith(kind):
                f.write(f"{r['series'][len(kind) + 1:]},{r['ranks']},{r['speedup']},{r['efficiency']}\n")
PY
for k in strong weak; do
  target/release/collide chart "$O/$k.csv" --x ranks --y speedup --series series \
    --title "MPI engine, $k scaling (model, 1M and 10M discs)" --out "$O/$k.png" --logx --logy
done
