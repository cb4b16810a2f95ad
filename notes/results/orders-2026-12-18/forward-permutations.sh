#!/bin/bash
# Builds one binary per order of grid::FORWARD (+x kept first) in a worktree of the commit under
# test (`git worktree add /tmp/wt-perm e3cec7b`), then counts collisions with collisions.sh
# (copied to /tmp/coll.sh).
cd /tmp/wt-perm
i=0
for P in "(1, 0), (-1, 1), (1, 1), (0, 1)" "(1, 0), (0, 1), (-1, 1), (1, 1)" "(1, 0), (0, 1), (1, 1), (-1, 1)" "(1, 0), (1, 1), (-1, 1), (0, 1)" "(1, 0), (1, 1), (0, 1), (-1, 1)"; do
  i=$((i+1))
  sed -i "s/^pub const FORWARD: .*/pub const FORWARD: [(isize, isize); 4] = [$P];/" src/grid.rs
  CARGO_TARGET_DIR=/tmp/wt-perm-target cargo build --release -q 2>&1 | tail -3
  cp /tmp/wt-perm-target/release/collide /tmp/coll-p$i
  echo "p$i = $P"
done
git checkout src/grid.rs
for i in 1 2 3 4 5; do /tmp/coll.sh /tmp/coll-p$i p$i; done
