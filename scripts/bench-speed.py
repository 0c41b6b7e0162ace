#!/usr/bin/env python3
"""Speed benchmark: octofarm against Intel Embree (full Whitted renders and primary
rays) and POV-Ray 3.7 (full renders), same machine, same run, one thread each, plus
octofarm's 2-thread scaling. Writes docs/benchmarks.md (the hand-written section below
the marker is kept).

usage: scripts/bench-speed.py [--repeat N] [--out docs/benchmarks.md] [SCENE ...]
Scenes: names in ../shared/scenes/spd (default: the SPD standard sizes
balls-3 balls-4 gears-4 mount-6 rings-7 tetra-6 teapot-12 tree-11).

Full Whitted renders: `run-whitted.sh --user-spheres` of ../shared/tools/embree-bench
(per scene N rounds of `octofarm render S --local --threads 1 --max-depth 5 --cutoff
0.0039` then `embree-whitted S` with point spheres, then with user-geometry spheres;
render seconds, parse and builds excluded on both sides; best of N). Primary rays:
`octofarm bench S --accel threaded --threads 1 --repeat N` (the item buffer) and the same
with `--walk` (the threaded octree walk), beside `embree-bench S --threads 1 --repeat N
--no-shadow` (single-ray rtcIntersect1 and its widest packets), both best of N. POV-Ray:
`povray +WT1 -A +W512 +H512` on the SPD export of the same scene (its reported trace
time; max_trace_level 5 and adc_bailout 1/255 are POV-Ray's defaults), best of N, beside
the octofarm render of the Whitted rounds. Scaling: `octofarm render` with `--threads 1`
and `--threads 2`, alternating, best of N. POV-Ray scenes are copied to a temporary
directory (the shared tree is never written). Needs `povray` (Debian: apt-get install -y
povray) and `libembree-dev`.
"""
import argparse, json, os, re, shutil, subprocess, sys, tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(ROOT, "..", "shared")
DEFAULT = ["balls-3", "balls-4", "gears-4", "mount-6", "rings-7", "tetra-6", "teapot-12", "tree-11"]
# Scenes with spheres: the Whitted goal is 0.7x of Embree there, 1.0x elsewhere.
SPHERE_SCENES = {"balls-3", "balls-4", "rings-7", "tree-11"}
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

def uptime():
    return run(["uptime"]).strip().split("load average:")[-1].strip()

def whitted(emb_dir, octofarm, scenes, repeat):
    """Rows of `run-whitted.sh --user-spheres`: per scene, its table cells by column name."""
    env = dict(os.environ, OCTOFARM=octofarm)
    out = run([os.path.join(emb_dir, "run-whitted.sh"), "--user-spheres", "--repeat", str(repeat),
               "--scenes", " ".join(scenes), "--dir", os.path.join(SHARED, "scenes", "spd")], cwd=ROOT, env=env)
    lines = [l for l in out.splitlines() if l.startswith("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = {}
    for l in lines[2:]:
        cells = [c.strip() for c in l.strip("|").split("|")]
        rows[cells[0]] = dict(zip(head, cells))
    return rows

def scaling(octofarm, nff, tmp, repeat):
    """Best render seconds with 1 and with 2 threads, runs alternating."""
    best = {1: [], 2: []}
    for _ in range(repeat):
        for t in (1, 2):
            js = os.path.join(tmp, "scale.json")
            run([octofarm, "render", nff, "--local", "--threads", str(t), "--max-depth", "5", "--cutoff", "0.0039", "-q",
                 "-o", os.path.join(tmp, "scale.png"), "--stats-json", js])
            best[t].append(json.load(open(js))["render_s"])
    return min(best[1]), min(best[2])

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
    load_start = uptime()
    # 1. Full Whitted renders beside Embree (the octofarm render times of these rounds
    #    are also the POV-Ray comparison's).
    wh = whitted(os.path.dirname(emb), octofarm, scenes, a.repeat)
    rows = []
    for s in scenes:
        nff = os.path.join(SHARED, "scenes", "spd", s + ".nff")
        bench = [octofarm, "bench", nff, "--accel", "threaded", "--threads", "1", "--repeat", str(a.repeat), "--json"]
        ours = json.loads(run(bench))
        walk = json.loads(run(bench + ["--walk"]))
        line = next(l for l in run([emb, nff, "--threads", "1", "--repeat", str(a.repeat), "--no-shadow"]).splitlines() if l.startswith("RESULT"))
        e = dict(kv.split("=", 1) for kv in line.split()[1:])
        packet_key = next(k for k in e if re.match(r"packet\d+_mrays", k))
        pov = []
        if povray:
            for _ in range(a.repeat):
                r = subprocess.run([povray, f"+I{s}.pov", f"+O{s}-pov.png", "+W512", "+H512", "+WT1", "-A", "-D", "+FN", "-V"],
                                   cwd=tmp, capture_output=True, text=True)
                m = re.search(r"Trace Time:.*\(([\d.]+) seconds\)", r.stderr + r.stdout)
                if m:
                    pov.append(float(m.group(1)))
        one, two = scaling(octofarm, nff, tmp, a.repeat)
        assert (walk["hits"], walk["checksum"]) == (ours["hits"], ours["checksum"]), s
        w = wh[s]
        user = w.get("Embree user-sph best s", "-")
        row = dict(scene=s, ours=ours["mrays_per_s"], walk=walk["mrays_per_s"], ours_hits=ours["hits"], single=float(e["single_mrays"]),
                   packet=float(e[packet_key]), packet_w=packet_key.split("_")[0][len("packet"):], emb_hits=int(e["hits"]),
                   render=float(w["octofarm best s"]), ew=float(w["Embree best s"]), ewu=float(user) if user != "-" else None,
                   of_mrays=float(w["octofarm Mrays/s"]), ew_mrays=float(w["Embree Mrays/s"]),
                   pov=min(pov) if pov else float("nan"), one=one, two=two)
        rows.append(row)
        print(row, file=sys.stderr)
    load_end = uptime()

    out = []
    out.append("# Speed: octofarm against Embree and POV-Ray\n")
    out.append("Produced by `scripts/bench-speed.py` (one command; it writes this file). "
               f"Machine: {lscpu()}, shared with other jobs (compiles; load average {load_start} at the start, {load_end} at the end): "
               f"every figure is one render thread unless it says otherwise, best of {a.repeat}, "
               "and each row's figures come from the same run, alternating programs scene by scene. "
               f"Embree: Debian `libembree-dev` (3.13) through `../shared/tools/embree-bench`; POV-Ray: {pov_version}. "
               "Wall-clock ratios on this shared VM move by up to ~0.3 between runs: compare within a row.\n")
    out.append("## Full Whitted renders against Embree, 512x512, one thread, ray-tree depth 5, cutoff 1/255\n")
    out.append("`run-whitted.sh --user-spheres` of `../shared/tools/embree-bench`: per scene, rounds of "
               "`octofarm render SCENE --local --threads 1 --max-depth 5 --cutoff 0.0039` and `embree-whitted SCENE` "
               "(the same image shaded by octofarm's rules, one ray at a time: `rtcIntersect1` / `rtcOccluded1`, robust mode) "
               "with spheres as Embree's point spheres and, where the scene has spheres, as user geometry in the one BVH (`--spheres user`). "
               "Render seconds: the pixel loop only, parse and builds (octree, item and light buffers; BVH) excluded on both sides. "
               "Ratio = octofarm / the faster Embree variant (below 1: octofarm faster). "
               "Goal: at most 1.0 on every scene, at most 0.7 on the sphere scenes (balls-3, balls-4, rings-7, tree-11).\n")
    out.append("| scene | octofarm s | Embree s | Embree user-sphere s | octofarm / faster Embree | goal | octofarm Mrays/s | Embree Mrays/s |")
    out.append("|---|---:|---:|---:|---:|---|---:|---:|")
    for r in rows:
        fast = min(r["ew"], r["ewu"]) if r["ewu"] else r["ew"]
        ratio = r["render"] / fast
        goal = 0.7 if r["scene"] in SPHERE_SCENES else 1.0
        user = f"{r['ewu']:.4f}" if r["ewu"] else "-"
        out.append(f"| {r['scene']} | {r['render']:.4f} | {r['ew']:.4f} | {user} | {ratio:.2f} | <= {goal}: {'met' if ratio <= goal else 'not met'} | {r['of_mrays']:.2f} | {r['ew_mrays']:.2f} |")
    out.append("\n## Primary rays, 512x512, one thread\n")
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
    out.append("\n## Full renders against POV-Ray, 512x512, one thread, ray-tree depth 5, cutoff 1/255\n")
    out.append("octofarm's render seconds of the Whitted rounds above against "
               "`povray +ISCENE.pov +W512 +H512 +WT1 -A` (its reported trace time; POV-Ray's defaults max_trace_level 5 and adc_bailout 1/255). "
               "Goal: faster than POV-Ray on every scene.\n")
    out.append("| scene | octofarm s | POV-Ray s | POV-Ray / octofarm | goal |")
    out.append("|---|---:|---:|---:|---|")
    for r in rows:
        sp = r["pov"] / r["render"]
        out.append(f"| {r['scene']} | {r['render']:.3f} | {r['pov']:.3f} | {sp:.2f}x | {'met' if sp > 1 else 'not met'} |")
    out.append("\n## Two threads, 512x512, ray-tree depth 5, cutoff 1/255\n")
    out.append("`octofarm render SCENE --local --threads 1` and `--threads 2`, alternating, best of each "
               "(render seconds; tiles of 32x32 pixels shared by a rayon pool; the two cores are shared with other jobs, "
               "so the second thread gets less than a whole core whenever anything else runs).\n")
    out.append("| scene | 1 thread s | 2 threads s | speed-up |")
    out.append("|---|---:|---:|---:|")
    for r in rows:
        out.append(f"| {r['scene']} | {r['one']:.4f} | {r['two']:.4f} | {r['one'] / r['two']:.2f}x |")
    out.append("\n## Reproduce\n")
    out.append("```sh\napt-get install -y povray libembree-dev   # once\nscripts/bench-speed.py            # ~10 minutes; rewrites docs/benchmarks.md\n```\n")
    old = open(a.out).read() if os.path.exists(a.out) else ""
    findings = old[old.index(MARKER):] if MARKER in old else MARKER + "\n## Findings (hand-written)\n\n(none yet)\n"
    open(a.out, "w").write("\n".join(out) + "\n" + findings)
    shutil.rmtree(tmp, ignore_errors=True)

if __name__ == "__main__":
    main()
