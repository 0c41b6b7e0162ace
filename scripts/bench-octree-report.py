#!/usr/bin/env python3
"""Helper of scripts/bench-octree.sh: `gen-random OUT` writes the random
sphere scenes of the auto-crossover measurement; `report OUT` turns the JSON
results into docs/octree-benchmark.md (on stdout)."""
import json, os, random, sys, glob, platform, subprocess

SCENES = ["thesis/table5-100sph", "thesis/table6-500sph", "spd/balls-4", "spd/gears-4", "spd/mount-6",
          "spd/rings-7", "spd/tetra-6", "spd/teapot-12", "spd/tree-11"]
ACCELS = [("glassner-123", "glassner"), ("threaded-1", "threaded, map 1"), ("threaded-12", "threaded, maps 1+2"),
          ("threaded-123", "threaded, maps 1+2+3")]


def gen_random(out):
    for n in [1, 2, 4, 8, 16, 32, 64]:
        rng = random.Random(n)
        lines = ["v", "from 0 0 -12", "at 0 0 0", "up 0 1 0", "angle 45", "hither 0.01", "resolution 256 256",
                 "b 0.1 0.1 0.2", "l 5 8 -10", "l -6 4 -8", "f 0.8 0.6 0.4 0.7 0.3 20 0 1"]
        for _ in range(n):
            x, y, z = (rng.uniform(-4, 4) for _ in range(3))
            lines.append(f"s {x:.4f} {y:.4f} {z:.4f} {rng.uniform(0.3, 1.2):.4f}")
        with open(os.path.join(out, f"random-{n}.nff"), "w") as f:
            f.write("\n".join(lines) + "\n")


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError):
        return None


def objects(scene):
    n = 0
    with open(os.path.join("scenes", scene + ".nff")) as f:
        for line in f:
            t = line.split()
            if t and t[0] in ("s", "p", "pp", "c"):
                n += 1
    return n


def c(d, k):
    return d["counters"].get(k, 0)


def searches(d):
    return c(d, "tree_searches_root") + c(d, "tree_searches_neighbour")


# Renders shorter than this (CPU seconds) are below the method's resolution:
# parse and build are wall times, and under load they eat a short render's CPU time.
MIN_RENDER_S = 0.02


def speedup(a, b):
    """a's render time over b's, or "-" when either is below MIN_RENDER_S."""
    if min(a["render_s"], b["render_s"]) < MIN_RENDER_S:
        return "-"
    return f"{a['render_s'] / b['render_s']:.2f}x"


def fmt(n):
    return f"{n:,}"


MARKER = "<!-- findings: hand-written, kept by the generator -->"


def report(out, old=None):
    p = lambda *a: print(*a)
    def r(s, tag):
        runs = []
        for f in glob.glob(os.path.join(out, f"render-{os.path.basename(s)}-{tag}-r*.json")):
            d = load(f)
            if not d:
                continue
            # CPU seconds of the render: the process' user+sys minus parse and build.
            try:
                with open(f[:-len(".json")] + ".time") as t:
                    _, user, sys_ = (float(x) for x in t.read().split()[-3:])
                d["wall_s"] = d["render_s"]
                d["render_s"] = max(0.001, user + sys_ - d["parse_s"] - d["build_s"])
            except (OSError, ValueError):
                pass
            runs.append(d)
        return min(runs, key=lambda d: d["render_s"]) if runs else None
    cpu = subprocess.run(["sh", "-c", "grep -m1 'model name' /proc/cpuinfo | cut -d: -f2"], capture_output=True,
                         text=True).stdout.strip()
    p("# Octree benchmark: brute force, Glassner's top-down search, the threaded octree")
    p()
    p("Produced by `scripts/bench-octree.sh` (one command; it writes this file). "
      f"Machine: {cpu}, one render thread (`--threads 1`), release build. "
      "Whitted renders with the default settings (ray-tree depth 10, no cutoff), "
      "octree with `--max-objects 8 --max-tree-depth 10` unless a table says otherwise. "
      "Every accelerator returns exactly the brute-force hit for every ray "
      "(`shared/tests/differential.rs`), so the images are byte-identical and all "
      "differences below are speed. *Render s* is CPU seconds of the render (process user+sys "
      "time, less parse and build), the least of 3 runs (brute force: 1 run): other jobs shared the "
      f"machine's 2 cores (load average {os.getloadavg()[0]:.1f} when the report was written), which inflates wall time but much less CPU time; "
      "a speed-up is left out (-) where a render took under 0.02 CPU seconds (below the method's resolution). Expect ~5-10 % "
      "noise still (cache and memory-bandwidth contention); the counters are exact and repeatable.")
    p()
    p("Counters, in the thesis' terms: *object tests* = ray-object intersection tests; "
      "*voxel visits* = leaves walked; *tree searches* = next-voxel searches that descend the "
      "tree (Glassner: from the root, every step; threaded: from the neighbour a pointer "
      "reached when that neighbour is subdivided, plus root searches for edge/corner exits "
      "without Map 3); *hops* = surround pointers followed; *edge/corner* = exits through "
      "an edge or corner; *mailbox* = tests saved because the ray had already tested the "
      "object in an earlier voxel. Both walks skip a leaf's tests when the ray misses the "
      "bounds of its objects' surfaces inside the leaf (`content_misses`; a departure from "
      "the thesis, like the hull clip, which lowers both walks' object tests alike). "
      "The first voxel of each ray is found from the root "
      "(`tree_searches_start`) unless the leaf its shading point's walk was in surely holds it "
      "(`start_hints`); neither is counted as a tree search.")
    p()
    p("## 1. Full renders, 512x512")
    p()
    p("| scene | objects | accelerator | render s | speed-up vs glassner | object tests | voxel visits | tree searches | hops | edge / corner exits | mailbox |")
    p("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for s in SCENES:
        g = r(s, "glassner-123-512")
        for tag, name in ACCELS:
            d = r(s, tag + "-512")
            if d is None:
                continue
            sp = speedup(g, d) if g else "-"
            p(f"| {os.path.basename(s)} | {fmt(objects(s))} | {name} | {d['render_s']:.2f} | {sp} | {fmt(d['object_tests'])} | "
              f"{fmt(c(d, 'voxel_visits'))} | {fmt(searches(d))} | {fmt(c(d, 'pointer_hops'))} | "
              f"{fmt(c(d, 'exits_edge'))} / {fmt(c(d, 'exits_corner'))} | {fmt(c(d, 'mailbox_skips'))} |")
    p()
    p("### Summary: threaded (maps 1+2+3) against Glassner")
    p()
    p("| scene | glassner s | threaded s | speed-up | glassner tree searches | threaded tree searches | fewer searches | descent levels, glassner | descent levels, threaded | rays |")
    p("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for s in SCENES:
        g, t = r(s, "glassner-123-512"), r(s, "threaded-123-512")
        if not (g and t):
            continue
        ratio = f"{searches(g) / searches(t):,.0f}x" if searches(t) else "all"
        p(f"| {os.path.basename(s)} | {g['render_s']:.2f} | {t['render_s']:.2f} | {speedup(g, t)} | "
          f"{fmt(searches(g))} | {fmt(searches(t))} | {ratio} | {fmt(c(g, 'descent_steps'))} | "
          f"{fmt(c(t, 'descent_steps'))} | {fmt(t['rays'])} |")
    p()
    p("*Descent levels* count every level walked down in any search, the first voxel of each ray "
      "included (the same in both walks).")
    p()
    p("### Build statistics (threaded, maps 1+2+3, 512x512 run)")
    p()
    keys = ["octree nodes", "octree leaves", "octree empty leaves", "octree depth reached", "octree smallest voxel side",
            "octree mean objects per full leaf", "octree max objects in a leaf", "octree memory (bytes)",
            "octree build time (s)"]
    p("| scene | " + " | ".join(k.replace("octree ", "") for k in keys) + " |")
    p("|---|" + "---:|" * len(keys))
    for s in SCENES:
        d = r(s, "threaded-123-512")
        if d:
            b = d["build_stats"]
            p(f"| {os.path.basename(s)} | " + " | ".join(str(b.get(k, "-")) for k in keys) + " |")
    p()
    p("## 2. Against no subdivision (brute force)")
    p()
    p("Brute force at 256x256 on the thesis scenes and 128x128 on the SPD standard sizes "
      "(at 512x512 it would take minutes to hours per scene); the threaded octree at the same size.")
    p()
    p("| scene | size | brute s | threaded s | speed-up | brute object tests | threaded object tests |")
    p("|---|---|---:|---:|---:|---:|---:|")
    for s in SCENES:
        for bs in ["256x256", "128x128"]:
            b, t = r(s, f"brute-{bs}"), r(s, f"threaded-123-{bs}")
            if b and t:
                p(f"| {os.path.basename(s)} | {bs} | {b['render_s']:.2f} | {t['render_s']:.3f} | {b['render_s'] / t['render_s']:,.1f}x | "
                  f"{fmt(b['object_tests'])} | {fmt(t['object_tests'])} |")
    p()
    p("## 3. Max tree depth (threaded, maps 1+2+3, 256x256)")
    p()
    p("Render seconds (object tests in millions, nodes).")
    p()
    p("| scene | depth 6 | depth 8 | depth 10 | depth 12 |")
    p("|---|---:|---:|---:|---:|")
    for s in SCENES:
        cells = []
        for dd in [6, 8, 10, 12]:
            d = r(s, f"depth-{dd}")
            cells.append(f"{d['render_s']:.2f} ({d['object_tests'] / 1e6:.1f} M, {d['build_stats'].get('octree nodes')})" if d else "-")
        p(f"| {os.path.basename(s)} | " + " | ".join(cells) + " |")
    p()
    p("## 4. `auto`: brute force or octree, by object count")
    p()
    p("Random sphere scenes (`scripts/bench-octree-report.py gen-random`), 256x256, one thread: "
      "primary rays only (`octofarm bench`, best of 5) and a full render.")
    p()
    p("| spheres | brute Mrays/s | threaded Mrays/s | brute render s | threaded render s |")
    p("|---:|---:|---:|---:|---:|")
    for n in [1, 2, 4, 8, 16, 32, 64]:
        bb, tb = load(f"{out}/cross-bench-{n}-brute.json"), load(f"{out}/cross-bench-{n}-threaded.json")
        br, tr = load(f"{out}/cross-render-{n}-brute.json"), load(f"{out}/cross-render-{n}-threaded.json")
        if bb and tb and br and tr:
            p(f"| {n} | {bb['mrays_per_s']:.2f} | {tb['mrays_per_s']:.2f} | {br['render_s']:.3f} | {tr['render_s']:.3f} |")
    p()
    p("## 5. Primary rays: octofarm (threaded) beside Embree")
    p()
    p("`octofarm bench SCENE --accel threaded --threads 1 --repeat 5` against "
      "`embree-bench SCENE --threads 1 --repeat 5 --no-shadow` (single-ray `rtcIntersect1`, Embree 3.13, "
      "BVH with quality high; cones as 64 triangles, polygons triangulated), scene resolution (512x512), best of 5.")
    p()
    p("| scene | octofarm Mrays/s | octofarm hits | octofarm checksum | Embree 1-ray Mrays/s | Embree hits | Embree checksum | Embree / octofarm |")
    p("|---|---:|---:|---:|---:|---:|---:|---:|")
    for s in SCENES:
        if not s.startswith("spd/"):
            continue
        n = os.path.basename(s)
        o = load(f"{out}/primary-{n}.json")
        e = {}
        try:
            with open(f"{out}/embree-{n}.txt") as f:
                for kv in f.read().split():
                    if "=" in kv:
                        k, v = kv.split("=", 1)
                        e[k] = v
        except OSError:
            pass
        if o:
            em = float(e["single_mrays"]) if "single_mrays" in e else None
            p(f"| {n} | {o['mrays_per_s']:.2f} | {fmt(o['hits'])} | {o['checksum']:.1f} | "
              f"{em if em is not None else '-'} | {fmt(int(e['hits'])) if 'hits' in e else '-'} | "
              f"{float(e['checksum']):.1f} | {em / o['mrays_per_s']:.1f}x |" if em else
              f"| {n} | {o['mrays_per_s']:.2f} | {fmt(o['hits'])} | {o['checksum']:.1f} | - | - | - | - |")

    p()
    p("## 6. The thesis' side by side: threaded against Glassner's top-down walk")
    p()
    p("As the thesis measured it: the walk alone, and whole renders whose every ray walks. "
      "*Walk alone*: `octofarm bench SCENE --accel glassner|threaded --walk --single --threads 1 --repeat 5` "
      "(primary rays at the scene's resolution, one at a time, every ray the outline keeps walks from its "
      "start; no item buffer), best of 5. *Renders, buffers off*: `octofarm render SCENE --local --threads 1 "
      "--accel glassner|threaded --walk` (512x512, depth 10: eye and shadow rays walk instead of using the "
      "item and light buffers), CPU seconds less parse and build, least of 3. Searches as the thesis counted "
      "them: *root searches* = voxel-to-voxel searches that descend from the root (every step of Glassner's "
      "walk; none with Map 3); *neighbour descents* = descents from the node a surround pointer reached when "
      "it is subdivided, counted apart; each ray's first voxel (a root search unless a start hint holds) is "
      "in neither.")
    p()
    p("| scene | walk alone: glassner Mrays/s | threaded Mrays/s | threaded / glassner | glassner root searches | threaded root searches | threaded neighbour descents | renders, buffers off: glassner s | threaded s | threaded / glassner | glassner root searches | threaded root searches | threaded neighbour descents |")
    p("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for s in SCENES:
        n = os.path.basename(s)
        wg, wt = load(f"{out}/walk-{n}-glassner.json"), load(f"{out}/walk-{n}-threaded.json")
        rg, rt = r(s, "glassner-walk-512"), r(s, "threaded-walk-512")
        if not (wg and wt and rg and rt):
            continue
        p(f"| {n} | {wg['mrays_per_s']:.2f} | {wt['mrays_per_s']:.2f} | {wt['mrays_per_s'] / wg['mrays_per_s']:.2f}x | "
          f"{fmt(c(wg, 'tree_searches_root'))} | {fmt(c(wt, 'tree_searches_root'))} | {fmt(c(wt, 'tree_searches_neighbour'))} | "
          f"{rg['render_s']:.2f} | {rt['render_s']:.2f} | {rg['render_s'] / rt['render_s']:.2f}x | "
          f"{fmt(c(rg, 'tree_searches_root'))} | {fmt(c(rt, 'tree_searches_root'))} | {fmt(c(rt, 'tree_searches_neighbour'))} |")
    p()
    p("The thesis measured 1.74x for the threaded walk at 500 spheres against a hash-table octree "
      "(Glassner's own layout: every descent step a hash look-up of the child's name). Our Glassner "
      "baseline descends a flattened node array instead (a step is a load and three compares against the "
      "node's stored centre, children contiguous), and shares everything else with the threaded walk "
      "(the exit computation, the leaf content bounds, the hull clip, mailboxes), so the ratio above is "
      "the pointer hops against the root descents alone.")

    # The hand-written findings of the previous report, if any.
    if old and os.path.exists(old):
        with open(old) as f:
            text = f.read()
        if MARKER in text:
            p()
            p(text[text.index(MARKER):].rstrip())


if __name__ == "__main__":
    {"gen-random": gen_random, "report": report}[sys.argv[1]](*sys.argv[2:])
