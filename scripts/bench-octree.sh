#!/usr/bin/env bash
# Octree benchmark: full renders with brute force, Glassner's top-down search
# and the threaded octree (maps 1, 12, 123), a max-tree-depth sweep, the
# `auto` crossover on random sphere scenes, and primary-ray Mrays/s beside
# Embree. Writes JSON under $OUT (default /tmp/bench-octree) and the report
# docs/octree-benchmark.md. One thread everywhere; do not compile meanwhile.
#
#   scripts/bench-octree.sh            # everything (~12 minutes on 2 cores)
#   EMBREE=/tmp/embree-bench/embree-bench scripts/bench-octree.sh
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/bench-octree}
EMBREE=${EMBREE:-/tmp/embree-bench/embree-bench}
mkdir -p "$OUT"
cargo build --release -p octofarm-cli --bin octofarm >&2
B=target/release/octofarm

SCENES="thesis/table5-100sph thesis/table6-500sph spd/balls-4 spd/gears-4 spd/mount-6 spd/rings-7 spd/tetra-6 spd/teapot-12 spd/tree-11"

# Each render is timed in process CPU seconds too (other jobs preempting us
# inflate wall time, not CPU time); the report keeps the run with the least.
render() { # scene accel maps size depth tag [repetitions [extra render args]]
  local s=$1 a=$2 m=$3 size=$4 d=$5 tag=$6 reps=${7:-1}
  shift $(( $# < 7 ? $# : 7 ))
  for i in $(seq 1 "$reps"); do
    /usr/bin/time -f "%e %U %S" -o "$OUT/render-$(basename "$s")-$tag-r$i.time" \
      "$B" render --local --threads 1 -q "scenes/$s.nff" -o "$OUT/img-$(basename "$s")-$tag.png" \
      --size "$size" --accel "$a" --maps "$m" --max-tree-depth "$d" \
      --stats-json "$OUT/render-$(basename "$s")-$tag-r$i.json" "$@"
  done
}

# 1. Full renders at 512x512, best of 3.
for s in $SCENES; do
  for a in glassner:123 threaded:1 threaded:12 threaded:123; do
    render "$s" "${a%%:*}" "${a##*:}" 512x512 10 "${a%%:*}-${a##*:}-512" 3
  done
  # Brute force: 256x256 on the thesis scenes, 128x128 on the SPD standard sizes.
  case $s in thesis/*) bs=256x256 ;; *) bs=128x128 ;; esac
  render "$s" brute 123 "$bs" 10 "brute-$bs"
  # The threaded octree at the same size, for the speed-up over no subdivision.
  render "$s" threaded 123 "$bs" 10 "threaded-123-$bs" 3
done

# 2. Max tree depth sweep (threaded, maps 123, 256x256, best of 3).
for s in $SCENES; do
  for d in 6 8 10 12; do render "$s" threaded 123 256x256 "$d" "depth-$d" 3; done
done

# 3. Auto crossover: random sphere scenes of N objects, brute vs threaded.
python3 scripts/bench-octree-report.py gen-random "$OUT"
for n in 1 2 4 8 16 32 64; do
  for a in brute threaded; do
    "$B" bench "$OUT/random-$n.nff" --accel "$a" --threads 1 --repeat 5 --size 256x256 --json > "$OUT/cross-bench-$n-$a.json"
    "$B" render --local --threads 1 -q "$OUT/random-$n.nff" -o "$OUT/cross.png" --size 256x256 --accel "$a" \
      --stats-json "$OUT/cross-render-$n-$a.json"
  done
done

# 4. Primary rays, Mrays/s, beside Embree's single-ray rtcIntersect1.
for s in $SCENES; do
  case $s in spd/*) ;; *) continue ;; esac
  n=$(basename "$s")
  "$B" bench "scenes/$s.nff" --accel threaded --threads 1 --repeat 5 --json > "$OUT/primary-$n.json"
  if [ -x "$EMBREE" ]; then
    "$EMBREE" "scenes/$s.nff" --threads 1 --repeat 5 --no-shadow | grep '^RESULT' > "$OUT/embree-$n.txt" || true
  fi
done

# 5. The thesis' side by side: the walk alone (primary rays, single rays, no item
#    buffer) and full renders with the item and light buffers off, Glassner's top-down
#    search against the threaded octree (maps 1+2+3).
for s in $SCENES; do
  n=$(basename "$s")
  for a in glassner threaded; do
    "$B" bench "scenes/$s.nff" --accel "$a" --threads 1 --repeat 5 --walk --single --json > "$OUT/walk-$n-$a.json"
    render "$s" "$a" 123 512x512 10 "$a-walk-512" 3 --walk
  done
done

python3 scripts/bench-octree-report.py report "$OUT" docs/octree-benchmark.md > "$OUT/report.md"
mv "$OUT/report.md" docs/octree-benchmark.md
echo "wrote docs/octree-benchmark.md" >&2
