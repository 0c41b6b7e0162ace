#!/usr/bin/env python3
"""The farm's overhead on this machine: `octofarm render --workers 1` against
`octofarm render --local --threads 1` (one-row tasks, leased in runs of 8 rows, the
default; one task a round trip, `--run-rows 1`; 32-row tasks), and `--workers 2` against
`--workers 1` (effective utilisation), same scene, same run, interleaved so that load from
other programs falls on every variant alike. Wall time and CPU time (user + system) of each whole command, median of
`--repeat` runs; the farm's images are checked byte-identical to the local one.

    scripts/farm-overhead.py [--scene scenes/spd/balls-4.nff] [--sizes 512x512,1024x1024]
                             [--repeat 5]

Needs a release build (cargo build --release).
"""
import argparse
import filecmp
import os
import resource
import statistics
import subprocess
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "octofarm")

VARIANTS = {
    "local-1": ["--local", "--threads", "1"],
    "farm-1": ["--workers", "1"],
    "farm-1-one": ["--workers", "1", "--run-rows", "1"],
    "farm-2": ["--workers", "2"],
    "farm-1-r32": ["--workers", "1", "--rows-per-task", "32"],
}


def run(scene, size, args, out):
    """(wall, cpu) seconds of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([BIN, "render", scene, "--size", size, "-o", out, "-q"] + args,
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=os.path.join(ROOT, "scenes/spd/balls-4.nff"))
    ap.add_argument("--sizes", default="512x512,1024x1024")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for size in a.sizes.split(","):
            times = {k: [] for k in VARIANTS}
            for _ in range(a.repeat):
                for name, args in VARIANTS.items():
                    times[name].append(run(a.scene, size, args, os.path.join(tmp, name + ".png")))
            for name in ("farm-1", "farm-1-one", "farm-2", "farm-1-r32"):
                if not filecmp.cmp(os.path.join(tmp, "local-1.png"),
                                   os.path.join(tmp, name + ".png"), shallow=False):
                    raise SystemExit(f"{name} image differs from the local one")
            med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
                   for k, v in times.items()}
            lw, lc = med["local-1"]
            fw, fc = med["farm-1"]
            tw, _ = med["farm-2"]
            print(f"{os.path.basename(a.scene)} {size}, median of {a.repeat}, images identical")
            best = {k: min(w for w, _ in v) for k, v in times.items()}
            print("  fastest runs: local {:.3f} s, ".format(best["local-1"]) + ", ".join(
                f"{k} {best[k]:.3f} s ({100 * (best[k] / best['local-1'] - 1):+.1f} %)"
                for k in ("farm-1", "farm-1-one", "farm-1-r32")))
            for k, (w, c) in med.items():
                print(f"  {k:10} wall {w:6.3f} s   cpu {c:6.3f} s   "
                      f"(walls {' '.join(f'{x:.2f}' for x, _ in times[k])})")
            print(f"  farm overhead, 1 worker (runs of 8 one-row tasks) vs local 1 thread: wall {100 * (fw / lw - 1):+.1f} %, "
                  f"cpu {100 * (fc / lc - 1):+.1f} %")
            for k, what in (("farm-1-one", "one task a round trip (--run-rows 1)"),
                            ("farm-1-r32", "32-row tasks (--rows-per-task 32)")):
                rw, rc = med[k]
                print(f"  the same with {what}: wall {100 * (rw / lw - 1):+.1f} %, "
                      f"cpu {100 * (rc / lc - 1):+.1f} %")
            print(f"  EU with 2 workers = T(1 worker) / (2 T(2 workers)) = {100 * fw / (2 * tw):.1f} %;"
                  f" against the local 1-thread time: {100 * lw / (2 * tw):.1f} %")


if __name__ == "__main__":
    main()
