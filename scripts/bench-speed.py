#!/usr/bin/env python3
"""Speed benchmark: octofarm against Intel Embree (primary rays) and
POV-Ray 3.7 (full renders), same machine, same run, one thread each. Writes
docs/benchmarks.md (the hand-written findings section below the marker is kept).

usage: scripts/bench-speed.py [--repeat N] [--out docs/benchmarks.md] [SCENE ...]
Scenes: names in ../shared/scenes/spd (default: the SPD standard sizes
balls-4 gears-4 mount-6 rings-7 tetra-6 teapot-12 tree-11).

Primary rays: `octofarm bench S --accel threaded --threads 1 --repeat N` (the item
buffer) and the same with `--walk` (the threaded octree walk), beside
`embree-bench S --threads 1 --repeat N --no-shadow` (single-ray rtcIntersect1 and
its widest packets), both best of N. Full renders: `octofarm render S --local
--threads 1 --max-depth 5 --cutoff 0.0039` (its render time: CPU seconds of the
render, parse and build excluded) beside `povray +WT1 -A +W512 +H512` on the SPD
export of the same scene (its reported trace time; max_trace_level 5 and
adc_bailout 1/255 are POV-Ray's defaults), best of N. POV-Ray scenes are copied
to a temporary directory (the shared tree is never written). Needs `povray`
(Debian: apt-get install -y povray) and `libembree-dev`.
"""
import argparse, json, os, re, shutil, subprocess, sys, tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(ROOT, "..", "shared")
DEFAULT = ["balls-4", "gears-4", "mount-6", "rings-7", "tetra-6", "teapot-12", "tree-11"]
MARKER = "<!-- findings: hand-written, kept by the generator -->"

def embree_binary():
    src = os.path.join(SHARED, "tools", "embree-bench")
    out = os.path.join(ROOT, "target", "embree-bench")
    exe = os.path.join(out, "embree-bench")
    if not os.path.exists(exe):
        os.makedirs(out, exist_ok=True)
        for f in os.listdir(src):
            shutil.copy(os.path.join(src, f), out)
        subprocess.run(["make", "-C", out], check=True, capture_output=True)
    return exe

def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, check=True, **kw).stdout

def lscpu():
    out = run(["lscpu"])
    get = lambda k: next((l.split(":", 1)[1].strip() for l in out.splitlines() if l.startswith(k + ":")), "?")
    return f"{get('Model name')}, {get('CPU(s)')} logical CPUs ({get('Core(s) per socket')} cores per socket x {get('Socket(s)')} sockets)"

def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "benchmarks.md"))
    ap.add_argument("scenes", nargs="*")
    a = ap.parse_args()
    scenes = a.scenes or DEFAULT
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "octofarm-cli", "--bin", "octofarm"], cwd=ROOT, check=True)
    octofarm = os.path.join(ROOT, "target", "release", "octofarm")
    emb = embree_binary()
    povray = shutil.which("povray")
    pov_version = "not installed"
    if povray:
        v = subprocess.run([povray, "--version"], capture_output=True, text=True)
        pov_version = next((l.strip() for l in (v.stdout + v.stderr).splitlines() if l.startswith("POV-Ray")), "povray")
    tmp = tempfile.mkdtemp(prefix="bench-speed-")
    for f in os.listdir(os.path.join(SHARED, "scenes", "pov")):
        shutil.copy(os.path.join(SHARED, "scenes", "pov", f), tmp)
    rows = []
    for s in scenes:
        nff = os.path.join(SHARED, "scenes", "spd", s + ".nff")
        bench = [octofarm, "bench", nff, "--accel", "threaded", "--threads", "1", "--repeat", str(a.repeat), "--json"]
        ours = json.loads(run(bench))
        walk = json.loads(run(bench + ["--walk"]))
        line = next(l for l in run([emb, nff, "--threads", "1", "--repeat", str(a.repeat), "--no-shadow"]).splitlines() if l.startswith("RESULT"))
        e = dict(kv.split("=", 1) for kv in line.split()[1:])
        packet_key = next(k for k in e if re.match(r"packet\d+_mrays", k))
        render = []
        for _ in range(a.repeat):
            js = os.path.join(tmp, "stats.json")
            run([octofarm, "render", nff, "--local", "--threads", "1", "--max-depth", "5", "--cutoff", "0.0039", "-q",
                 "-o", os.path.join(tmp, s + "-octofarm.png"), "--stats-json", js])
            render.append(json.load(open(js))["render_s"])
        pov = []
        if povray:
            for _ in range(a.repeat):
                r = subprocess.run([povray, f"+I{s}.pov", f"+O{s}-pov.png", "+W512", "+H512", "+WT1", "-A", "-D", "+FN", "-V"],
                                   cwd=tmp, capture_output=True, text=True)
                m = re.search(r"Trace Time:.*\(([\d.]+) seconds\)", r.stderr + r.stdout)
                if m:
                    pov.append(float(m.group(1)))
        assert (walk["hits"], walk["checksum"]) == (ours["hits"], ours["checksum"]), s
        row = dict(scene=s, ours=ours["mrays_per_s"], walk=walk["mrays_per_s"], ours_hits=ours["hits"], single=float(e["single_mrays"]),
                   packet=float(e[packet_key]), packet_w=packet_key.split("_")[0][len("packet"):], emb_hits=int(e["hits"]),
                   render=min(render), pov=min(pov) if pov else float("nan"))
        rows.append(row)
        print(row, file=sys.stderr)

    out = []
    out.append("# Speed: octofarm against Embree (primary rays) and POV-Ray (full renders)\n")
    out.append("Produced by `scripts/bench-speed.py` (one command; it writes this file). "
               f"Machine: {lscpu()}, shared with other jobs (compiles): every figure is one render thread, best of {a.repeat}, "
               "and each row's figures come from the same run, alternating programs scene by scene. "
               f"Embree: Debian `libembree-dev` (3.13) through `../shared/tools/embree-bench`; POV-Ray: {pov_version}.\n")
    out.append("## Primary rays, 512x512, one thread\n")
    out.append("`octofarm bench SCENE --accel threaded --threads 1` (f64, exact: the brute-force hit for every ray; "
               "the item buffer: each object in the threaded octree listed, nearest first, in the 8x8-pixel tiles its projected box may be seen in, "
               "and each eye ray tests only what its pixel lists, up to the first entry whose distance is past its hit, with no walk) "
               "and `--walk` (the threaded octree walk, maps 1+2+3: pixels cast as 2x2 packets walked together while they share leaves; "
               "a pixel outside the outline of what the octree holds skips the walk, and the others start it at the nearest content box they see; "
               "the same hits and checksum, checked by the script) "
               "against `embree-bench SCENE --threads 1 --no-shadow` (BVH, quality high; single rays `rtcIntersect1`, packets `rtcIntersectN` at the widest native width; "
               "cones as 64 triangles, polygons triangulated). Goal: at least 0.5x Embree's single-ray throughput on balls-4, teapot-12, tetra-6, gears-4.\n")
    out.append("| scene | octofarm Mrays/s | octofarm `--walk` Mrays/s | Embree 1-ray Mrays/s | Embree packet Mrays/s | octofarm / Embree 1-ray | goal 0.5x | `--walk` / Embree 1-ray | octofarm / Embree packet | hits (octofarm / Embree) |")
    out.append("|---|---:|---:|---:|---:|---:|---|---:|---:|---:|")
    goal_scenes = {"balls-4", "teapot-12", "tetra-6", "gears-4"}
    for r in rows:
        ratio = r["ours"] / r["single"]
        goal = ("met" if ratio >= 0.5 else "not met") if r["scene"] in goal_scenes else "-"
        out.append(f"| {r['scene']} | {r['ours']:.2f} | {r['walk']:.2f} | {r['single']:.2f} | {r['packet']:.2f} (x{r['packet_w']}) | {ratio:.2f}x | {goal} | {r['walk'] / r['single']:.2f}x | {r['ours'] / r['packet']:.2f}x | {r['ours_hits']:,} / {r['emb_hits']:,} |")
    out.append("\n## Full renders, 512x512, one thread, ray-tree depth 5, cutoff 1/255\n")
    out.append("`octofarm render SCENE --local --threads 1 --max-depth 5 --cutoff 0.0039` (render seconds, parse and build excluded) against "
               "`povray +ISCENE.pov +W512 +H512 +WT1 -A` (its reported trace time; POV-Ray's defaults max_trace_level 5 and adc_bailout 1/255). "
               "Goal: faster than POV-Ray on every scene.\n")
    out.append("| scene | octofarm s | POV-Ray s | POV-Ray / octofarm | goal |")
    out.append("|---|---:|---:|---:|---|")
    for r in rows:
        sp = r["pov"] / r["render"]
        out.append(f"| {r['scene']} | {r['render']:.3f} | {r['pov']:.3f} | {sp:.2f}x | {'met' if sp > 1 else 'not met'} |")
    out.append("\n## Reproduce\n")
    out.append("```sh\napt-get install -y povray libembree-dev   # once\nscripts/bench-speed.py            # ~5 minutes; rewrites docs/benchmarks.md\n```\n")
    old = open(a.out).read() if os.path.exists(a.out) else ""
    findings = old[old.index(MARKER):] if MARKER in old else MARKER + "\n## Findings (hand-written)\n\n(none yet)\n"
    open(a.out, "w").write("\n".join(out) + "\n" + findings)
    shutil.rmtree(tmp, ignore_errors=True)

if __name__ == "__main__":
    main()
