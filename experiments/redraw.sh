#!/usr/bin/env bash
# Redraw every committed chart from the data committed beside it, with today's chart code
# (`make redraw`): no simulation runs. The sweeps' charts come from their summary.csv and
# runs/*.json (`collide plot`), the trade's from its per-scene CSVs (`trade.py --charts`),
# the others from the CSV their script wrote, with that script's own chart arguments.
set -euo pipefail
cd "$(dirname "$0")/.."
B=target/release/collide
test -x "$B" || { echo "build first: cargo build --release" >&2; exit 1; }
for s in notes/results/*/scaling notes/results/*/strategies notes/results/*/cellsize; do
  if [ -f "$s/summary.csv" ]; then "$B" plot "$s/summary.csv" >/dev/null; echo "redrew $s"; fi
done
python3 experiments/trade.py --charts && echo "redrew notes/results/trade"
# experiments/exact.py kurtosis (its title names the scene of kurtosis.md's command).
"$B" chart notes/results/exact/kurtosis.csv --x collision_times --y kurtosis --series series \
  --title "Kurtosis of the speeds from an equal-speed start, gas-10000-0.3" \
  --out notes/results/exact/kurtosis.png >/dev/null && echo "redrew notes/results/exact/kurtosis.png"
# experiments/mpi_model.sh
for k in strong weak; do
  "$B" chart "notes/results/mpi-model/$k.csv" --x ranks --y speedup --series series \
    --title "MPI engine, $k scaling (model, 1M and 10M discs)" \
    --out "notes/results/mpi-model/$k.png" --logx --logy >/dev/null
done && echo "redrew notes/results/mpi-model"
# experiments/pareto.py (notes/results/README.md: --preset rush-100k-0.9 --steps 30)
python3 experiments/pareto.py --redraw notes/results/pareto/pareto.csv --preset rush-100k-0.9 \
  --steps 30 >/dev/null && echo "redrew notes/results/pareto"
