#!/usr/bin/env python3
"""Master CPU per task message, measured: `octofarm serve` and one `octofarm-worker` as
separate processes on loopback, one job of many one-row tasks, and the master process's
own CPU time (utime + stime from /proc) over the job, divided by the tasks.

Each task is one CompleteTask carrying the next lease (`lease_next`), so this is the
master's cost per result message in steady state: decode, checks, the durable store's
append and fdatasync, scheduling, the answer. Used by `octofarm simulate --master-us`
(docs/scaling.md, "Master cost per message").

    scripts/master-cost.py [--scene scenes/spd/balls-1.nff] [--size 64x2048]
                           [--results lz4|rgb8|float] [--repeat 3]

Prints one line per run and the median. Needs a release build (cargo build --release).
"""
import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release")


def cpu_seconds(pid):
    """(user, system) CPU seconds of process `pid` so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    # utime and stime are fields 14 and 15 of stat (1-based), 12 and 13 after the name.
    tick = os.sysconf("SC_CLK_TCK")
    return int(fields[11]) / tick, int(fields[12]) / tick


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_healthy(url, deadline):
    while time.time() < deadline:
        r = subprocess.run([os.path.join(BIN, "octofarm"), "health", "--master", url],
                           capture_output=True)
        if r.returncode == 0:
            return
        time.sleep(0.05)  # polling a process we started: no event to await
    sys.exit("master did not come up")


def run_once(args):
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory(dir=args.data_parent) as data:
        master = subprocess.Popen(
            [os.path.join(BIN, "octofarm"), "serve", "--listen", f"127.0.0.1:{port}",
             "--data-dir", data, "--results", args.results, "--policy", "rows:1"],
            stderr=subprocess.DEVNULL)
        worker = None
        try:
            wait_healthy(url, time.time() + 20)
            worker = subprocess.Popen(
                [os.path.join(BIN, "octofarm-worker"), "--master", url, "--threads", "1",
                 "--name", "cost"], stderr=subprocess.DEVNULL)
            # Warm the worker's scene cache and the master's first-job paths.
            subprocess.run([os.path.join(BIN, "octofarm"), "submit", args.scene, "--master", url,
                            "--size", "16x16", "--wait", "-q", "-o", os.path.join(data, "w.png")],
                           check=True, capture_output=True)
            before = cpu_seconds(master.pid)
            t0 = time.time()
            subprocess.run([os.path.join(BIN, "octofarm"), "submit", args.scene, "--master", url,
                            "--size", args.size, "--wait", "-q", "-o",
                            os.path.join(data, "out.png")], check=True, capture_output=True)
            wall = time.time() - t0
            after = cpu_seconds(master.pid)
            user, system = after[0] - before[0], after[1] - before[1]
        finally:
            if worker:
                worker.terminate()
                worker.wait()
            master.terminate()
            master.wait()
    tasks = int(args.size.split("x")[1])
    return (user + system) / tasks * 1e6, user / tasks * 1e6, wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=os.path.join(ROOT, "scenes/spd/balls-1.nff"))
    ap.add_argument("--size", default="64x2048")
    ap.add_argument("--results", default="lz4", choices=["lz4", "rgb8", "float"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--data-parent", default=None,
                    help="where the master's --data-dir goes (e.g. /dev/shm: no real fsync)")
    args = ap.parse_args()
    per = []
    for i in range(args.repeat):
        us, user, wall = run_once(args)
        per.append(us)
        print(f"run {i + 1}: master CPU {us:.1f} us a task, {user:.1f} of it user "
              f"({args.size}, {args.results}, job wall {wall:.2f} s)")
    print(f"median: {statistics.median(per):.1f} us a task")


if __name__ == "__main__":
    main()
