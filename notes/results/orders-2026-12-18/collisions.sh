#!/bin/bash
# usage: collisions.sh BIN LABEL
# Prints, per scene, the collisions and passes per step (means over the run) of BIN at 2 threads.
# /tmp/sc/rush-100k-0.9.in and rush-100k-0.7.in are `collide gen --preset rush-100k-0.9 --out F`
# (and 0.7); the 10k scenes are the course's (../shared/data/standard from the project root).
B=$1; L=$2
for s in /tmp/sc/rush-100k-0.9.in /tmp/sc/rush-100k-0.7.in /work/shared/data/standard/10k_density_0.9.in /work/shared/data/standard/10k_density_0.8.in /work/shared/data/standard/10k_density_0.7.in; do
  $B run $s -t 2 -q --out /tmp/coll-$L.out --stats-json /tmp/coll-$L.json || echo FAIL
  python3 -c "
import json,sys;d=json.load(open('/tmp/coll-$L.json'))['summary'];print('$L', '$(basename $s .in)', d['collisions_mean'], d['passes_mean'], round(d['wall_s'],3))"
done
