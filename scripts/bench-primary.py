#!/usr/bin/env python3
"""Primary-ray benchmark: `octofarm bench` beside Intel Embree's harness, same
scenes, same camera, same run, one thread each. Prints a Markdown table.

usage: scripts/bench-primary.py [--accel A[,B...]] [--size WxH] [--repeat N]
                                [--embree PATH] [SCENE.nff ...]
Default scenes: the SPD files in ../shared/scenes/spd if present, else scenes/spd.
Embree: built from ../shared/tools/embree-bench into target/embree-bench
(needs Debian's libembree-dev); skipped with a note when it cannot be built.
"""
import argparse, json, os, re, shutil, subprocess, sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

def embree_binary(explicit):
    if explicit:
        return explicit
    src = os.path.join(ROOT, "..", "shared", "tools", "embree-bench")
    out = os.path.join(ROOT, "target", "embree-bench")
    exe = os.path.join(out, "embree-bench")
    if os.path.exists(exe):
        return exe
    if not os.path.isdir(src):
        return None
    os.makedirs(out, exist_ok=True)
    for f in os.listdir(src):
        shutil.copy(os.path.join(src, f), out)
    r = subprocess.run(["make", "-C", out], capture_output=True, text=True)
    return exe if r.returncode == 0 else None

def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--accel", default="auto")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--embree")
    ap.add_argument("scenes", nargs="*")
    a = ap.parse_args()
    scenes = a.scenes
    if not scenes:
        d = os.path.join(ROOT, "..", "shared", "scenes", "spd")
        d = d if os.path.isdir(d) else os.path.join(ROOT, "scenes", "spd")
        scenes = sorted(os.path.join(d, f) for f in os.listdir(d) if f.endswith(".nff"))
    octofarm = os.path.join(ROOT, "target", "release", "octofarm")
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "octofarm-cli", "--bin", "octofarm"], cwd=ROOT, check=True)
    emb = embree_binary(a.embree)
    w, h = a.size.lower().split("x")
    accels = a.accel.split(",")
    head = "| scene | " + " | ".join(f"{x} Mrays/s" for x in accels) + " | Embree 1-ray Mrays/s | Embree packet Mrays/s | ratio (last/Embree 1-ray) | hits (ours / Embree) | checksum (ours / Embree) |"
    print(f"Primary rays, {a.size}, 1 thread, best of {a.repeat}.\n")
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for s in scenes:
        ours = []
        for acc in accels:
            r = subprocess.run([octofarm, "bench", s, "--accel", acc, "--threads", "1", "--repeat", str(a.repeat), "--size", a.size, "--json"],
                               capture_output=True, text=True, check=True)
            ours.append(json.loads(r.stdout))
        e = {}
        if emb:
            r = subprocess.run([emb, s, "--width", w, "--height", h, "--threads", "1", "--repeat", str(a.repeat)], capture_output=True, text=True)
            line = next((l for l in r.stdout.splitlines() if l.startswith("RESULT")), "")
            e = dict(kv.split("=", 1) for kv in line.split()[1:])
        single = float(e.get("single_mrays", "nan"))
        packet = next((float(v) for k, v in e.items() if re.match(r"packet\d+_mrays", k)), float("nan"))
        last = ours[-1]
        ratio = last["mrays_per_s"] / single if single == single and single > 0 else float("nan")
        cells = " | ".join(f"{o['mrays_per_s']:.2f}" for o in ours)
        print(f"| {os.path.basename(s)} | {cells} | {single:.2f} | {packet:.2f} | {ratio:.2f} | {last['hits']} / {e.get('hits', '-')} | {last['checksum']:.1f} / {e.get('checksum', '-')} |")
        sys.stdout.flush()

if __name__ == "__main__":
    main()
