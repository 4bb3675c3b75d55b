#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Runs the speed suite and writes docs/BENCHMARKS.md.

Usage: bench/speed/run_speed.py [--build build] [--json-dir DIR] [--only SECTION [--reuse-json]]

Needs a build with -DKDEREG_BUILD_BENCH=ON (speed_bench) and the tools (kdereg_icp). Four parts,
each a single run in which the compared estimators alternate, so that every ratio compares calls
made under the same machine conditions:
  1. speed_bench BM_Interleaved/{150,1e4,1e5,1e6}: PCL's SVD, the floor, the plugin with
     max_iterations = 0, the plugin's default (Params::icp()) and Params{} called in turn on the same
     pairs (10 % gross outliers); medians of the calls. Three times: with glibc's default heap; with
     GLIBC_TUNABLES=glibc.malloc.hugetlb=1 (huge pages: fewer page faults); and with glibc's mmap
     and trim thresholds raised (NOFAULT: every call's memory is reused from the heap, so no call
     pays page faults, the setting where PCL's SVD is fastest).
  2. speed_bench BM_IcpPaired (cturtle, 10 forced iterations), BM_IcpPairedTwoPhase
     (IterativeClosestPointKDE, to convergence) and BM_IcpPairedMillion (a 1e6-point
     cloud made from cturtle): SVD and KDE ICP runs alternated, median ratio.
  3. kdereg_icp on cturtle with the docs/TOOLS.md command, --estimator svd and kde alternated five
     times each: ICP time (the tool's -v line) and ICP iterations; the same with --voxel-leaf 0.025
     (about 10^4 points), with the time per iteration, with the default threads and with
     OMP_NUM_THREADS=1.
  4. speed_bench BM_PointToPlaneInterleaved (one point-to-plane estimate, PCL's LLS against KDE)
     and BM_PointToPlaneIcpIteration (one point-to-plane ICP iteration with each, 10^4 and 10^6
     correspondences; once with the default threads, once with OMP_NUM_THREADS=1).
  5. speed_bench BM_DensityExact / BM_DensityBinned (the public density evaluators, one thread).
--only SECTION reruns one section of SECTIONS below (the heading's text, e.g. "One point-to-plane
ICP iteration") and replaces it in docs/BENCHMARKS.md (a missing one goes after the section it
follows), leaving the rest of the file as it is; such a section names its own host, date and load.
Command lines in the report are relative to the repository; the host is read from /proc/cpuinfo.
"""
import argparse
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HUGETLB = "glibc.malloc.hugetlb=1"
NOFAULT = "glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=4294967296"
REUSE_JSON = False  # --reuse-json: read speed_bench's JSON of an earlier run instead of running it
TOOLS_GUESS = ("0.999446771477 -0.0281098115557 0.0177760929186 0.03 0.0282962930805 "
               "0.99954622829 -0.0103275025863 -0.02 -0.017477722479 0.0108247866523 "
               "0.999788654272 0.01 0 0 0 1")


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def bench(build, flt, out, tunables="", threads=None):
    exe = os.path.join(ROOT, build, "bench", "speed_bench")
    cmd = [exe, f"--benchmark_filter={flt}", "--benchmark_out_format=json",
           f"--benchmark_out={out}"]
    env = dict(os.environ)
    if tunables:
        env["GLIBC_TUNABLES"] = tunables
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    shown = (f"OMP_NUM_THREADS={threads} " if threads else "") + (
        f"GLIBC_TUNABLES={tunables} " if tunables else "") + " ".join(
        [os.path.relpath(exe, ROOT)] + cmd[1:3])
    if not (REUSE_JSON and os.path.exists(out)):
        print("running:", shown, file=sys.stderr)
        subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    with open(out) as f:
        data = json.load(f)
    def key(name):  # "BM_X/arg/min_time:5.000/real_time" -> "BM_X/arg"
        return "/".join(p for p in name.split("/")
                        if not p.startswith(("min_time:", "iterations:", "real_time",
                                             "process_time")))
    return {key(b["name"]): b for b in data["benchmarks"]}, shown


def tool_icp(build, reps, extra=(), threads=None):
    """kdereg_icp with svd and kde alternated: ICP seconds, the set of iteration counts and the
    paired time ratios per estimator, the iterations per run, and the tool's -v text of one run."""
    exe = os.path.join(ROOT, build, "apps", "kdereg_icp")
    cloud = os.path.join(ROOT, "data", "pcl", "cturtle.pcd")
    times = {"svd": [], "kde": []}
    iters = {"svd": set(), "kde": set()}
    runs = {"svd": [], "kde": []}
    env = dict(os.environ, **({"OMP_NUM_THREADS": str(threads)} if threads else {}))
    for _ in range(reps):
        for est in ("svd", "kde"):
            cmd = [exe, cloud, cloud, "--initial-guess", TOOLS_GUESS,
                   "--max-correspondence-distance", "0.1", *extra, "-v", "--estimator", est]
            r = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
            text = r.stdout + r.stderr
            m = re.search(r"ICP (\d+) iterations in ([0-9.]+) ms", text)
            if not m:
                raise SystemExit("kdereg_icp -v printed no ICP time:\n" + text)
            times[est].append(float(m.group(2)) * 1e-3)
            iters[est].add(int(m.group(1)))
            runs[est].append(int(m.group(1)))
    ratios = [k / s for k, s in zip(times["kde"], times["svd"])]
    return times, iters, ratios, runs, text


def host_line(json_path=None):
    """Host, time and load average at the start: of the speed_bench run that wrote json_path (its
    JSON context), else now."""
    when, load = time.strftime('%Y-%m-%d %H:%M'), os.getloadavg()[0]
    if json_path:
        with open(json_path) as f:
            context = json.load(f)["context"]
        when, load = context["date"][:16].replace("T", " "), context["load_avg"][0]
    return (f"{cpu_model()}, {os.cpu_count()} cores, {when}, load average {load:.1f} at the start "
            f"(other jobs on the machine count)")


# ------------------------------------------------------------------ sections that run on their own
# Each returns its whole section, heading to the blank line before the next one.

def section_plane_estimate(a, jd):
    plane, cmd_plane = bench(a.build, "BM_PointToPlaneInterleaved/",
                             os.path.join(jd, "speed_point_to_plane.json"), NOFAULT)
    plane_rows = "\n".join(
        f"| {n:,} | {plane[f'BM_PointToPlaneInterleaved/{n}']['lls_ms']:.3g} ms | "
        f"{plane[f'BM_PointToPlaneInterleaved/{n}']['kde_ms']:.3g} ms | "
        f"{plane[f'BM_PointToPlaneInterleaved/{n}']['kde_x_lls']:.2f}× |" for n in (10000, 1000000))
    return f"""## One point-to-plane estimate

`{cmd_plane}`: PCL's `TransformationEstimationPointToPlaneLLS` against
`TransformationEstimationPointToPlaneKDE` (`Params::icp()`) on the same n correspondences with
target normals, called in turn (median time per call; no page faults, as the last table above):

| n | PCL LLS | KDE | ratio KDE / LLS |
|---|---|---|---|
{plane_rows}

"""


def ms(v):
    return f"{v:,.0f} ms" if v >= 100 else f"{v:.3g} ms"


def section_plane_icp(a, jd):
    runs = []
    for threads in (None, 1):
        name = "speed_point_to_plane_icp" + (f"_{threads}thread" if threads else "") + ".json"
        res, shown = bench(a.build, "BM_PointToPlaneIcpIteration/", os.path.join(jd, name),
                           NOFAULT, threads)
        runs.append((threads, res, shown))
    host = host_line(os.path.join(jd, "speed_point_to_plane_icp.json"))
    rows = []
    for n in (10000, 1000000):
        for threads, res, _ in runs:
            c = res[f"BM_PointToPlaneIcpIteration/{n}"]
            rows.append(
                f"| {c['pairs']:,.0f} | {threads or 'default'} | {ms(c['lls_iter_ms'])} | "
                f"{ms(c['kde_iter_ms'])} | {c['kde_x_lls']:.2f}× | {ms(c['lls_est_ms'])} "
                f"({100 * c['lls_est_share']:.1f} %) | {ms(c['kde_est_ms'])} "
                f"({100 * c['kde_est_share']:.1f} %) |")
    iters = {f"{c['iterations']:.0f}" for _, res, _ in runs for c in res.values()}
    errors = "; ".join(
        f"{c['points']:,.0f} points: LLS {c['lls_err_deg']:.2f}°, KDE {c['kde_err_deg']:.2f}°"
        for c in (runs[0][1][f"BM_PointToPlaneIcpIteration/{n}"] for n in (10000, 1000000)))
    worst = [max(res[f"BM_PointToPlaneIcpIteration/{n}"]["kde_x_lls"] for n in (10000, 1000000))
             for _, res, _ in runs]
    verdict = [f"{w:.2f}× ({'met' if w <= 1.2 else 'not met'})" for w in worst]
    threads_cost = ", ".join(
        f"{runs[0][1][k]['kde_est_ms'] / runs[1][1][k]['kde_est_ms']:.2f}× at "
        f"{runs[0][1][k]['pairs']:,.0f}" for k in
        (f"BM_PointToPlaneIcpIteration/{n}" for n in (10000, 1000000)))
    rest = ", ".join(
        ms(c["lls_iter_ms"] * (1.0 - c["lls_est_share"])) + f" at {c['pairs']:,.0f}"
        for c in (runs[0][1][f"BM_PointToPlaneIcpIteration/{n}"] for n in (10000, 1000000)))
    return f"""## One point-to-plane ICP iteration

`{runs[0][2]}` and `{runs[1][2]}` (this section alone:
`/usr/bin/python3 bench/speed/run_speed.py --only "One point-to-plane ICP iteration"`):
`pcl::IterativeClosestPointWithNormals` with PCL's `TransformationEstimationPointToPlaneLLS` and
with `TransformationEstimationPointToPlaneKDE` (`Params::icp()`), runs alternated on the same
clouds, each exactly {', '.join(sorted(iters))} iterations (every run checked: estimator calls and PCL's
convergence state; no epsilon can stop it), max correspondence distance 0.1 m. Source = target
moved by 3° and 3 cm; target: cturtle voxel-downsampled with a 2.5 cm leaf, and the 1,003,188-point
cloud of `BM_IcpPairedMillion`; normals by `pcl::NormalEstimation` (20 nearest neighbours; on the
large cloud each point has its cturtle point's) and the target's k-d tree, both once outside the
timing. An iteration is the
correspondence search, the distance rejection, the estimate and the move of the source with its
normals: run time / iterations, median over the runs (21 at 10⁴, 3 at 10⁶), ratio = median of the
paired runs' ratios. Estimate = the estimator's time per call inside ICP (a forwarding wrapper times
each call) and its share of the run. No page faults, as the last table of the first section.

Host: {host}.

| correspondences (first iteration) | OpenMP threads | LLS iteration | KDE iteration | ratio KDE / LLS | LLS estimate (share) | KDE estimate (share) |
|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Target: one KDE iteration ≤ 1.2× one LLS iteration at 10⁴ and 10⁶ correspondences; the largest
ratio above is {verdict[0]} with the default threads, {verdict[1]} on one thread.

- KDE's estimate with the default threads against one thread, in this run: {threads_cost}
  correspondences. With other jobs on the 2 cores OpenMP's threads wait for a core, so the
  default threads' rows depend on the load.
- An iteration without the estimate (the correspondence search, the rejection, moving the
  source), LLS's runs with the default threads: about {rest} correspondences.
- Rotation error after the iterations (3° at the start; default threads): {errors}.
  The start turns cturtle, a sphere about the origin, about its centre: docs/ICP.md, "The speed
  benchmark's start (point-to-plane)".

"""


def section_voxel_icp(a, jd):
    host = host_line()
    rows, paired, points = [], [], 0
    for threads in (None, 1):
        times, iters, ratios, runs, text = tool_icp(a.build, a.tool_reps,
                                                    ("--voxel-leaf", "0.025"), threads)
        m = re.search(r"voxel leaf [0-9.]+: source \d+ -> (\d+)", text)
        points = int(m.group(1)) if m else 0
        per = {e: [t / i for t, i in zip(times[e], runs[e])] for e in times}
        per_ratio = [k / s for k, s in zip(per["kde"], per["svd"])]
        for e, name in (("svd", "svd"), ("kde", "kde (default)")):
            rows.append(f"| {name} | {threads or 'default'} | {statistics.median(times[e]):.3g} s | "
                        f"{', '.join(map(str, sorted(iters[e])))} | "
                        f"{1e3 * statistics.median(per[e]):.3g} ms |")
        paired.append(
            f"- {'`OMP_NUM_THREADS=' + str(threads) + '`' if threads else 'default threads'}: ICP "
            f"time {statistics.median(ratios):.2f}× (range {min(ratios):.2f}–{max(ratios):.2f}), "
            f"time per iteration {statistics.median(per_ratio):.2f}× "
            f"(range {min(per_ratio):.2f}–{max(per_ratio):.2f})")
    return f"""## Point-to-point ICP on 10⁴ points

`kdereg_icp` with the docs/TOOLS.md command and `--voxel-leaf 0.025` on cturtle (both clouds
downsampled to {points:,} points), `--estimator svd` and kde alternated {a.tool_reps} times, each
run to PCL's convergence (ICP time and iterations from `-v`), then the same with
`OMP_NUM_THREADS=1`; this section alone:
`/usr/bin/python3 bench/speed/run_speed.py --only "Point-to-point ICP on 10⁴ points"`.

Host: {host}.

| estimator | OpenMP threads | ICP time (median) | ICP iterations | time per iteration (median) |
|---|---|---|---|---|
{chr(10).join(rows)}

Median of the paired ratios KDE / SVD:
{chr(10).join(paired)}

"""


def section_density(a, jd):
    out = os.path.join(jd, "speed_density.json")
    res, shown = bench(a.build, "BM_Density(Exact|Binned)/", out, NOFAULT, 1)
    sizes = sorted({int(k.split("/")[1]) for k in res})
    rows = []
    for n in sizes:
        ex, bi = res.get(f"BM_DensityExact/{n}"), res[f"BM_DensityBinned/{n}"]
        rows.append(f"| {n:,} | {ms(ex['real_time']) if ex else '–'} | {ms(bi['real_time'])} | "
                    f"{bi['grid_nodes']:,.0f} | {bi['exact_path']:,.0f} |")
    return f"""## Density evaluators

`{shown}`: the public evaluators of eq. 20 (fast_density.h) on the residuals of the speed
benchmark's pairs under the truth (10 % gross outliers), one thread, median time per call:
`densityWeightsExact()` (O(n²)) and `densityWeightsBinned()` with its defaults (the estimator's
density grid, tricubic interpolation, exact sums off the grid), with the binned evaluator's grid
nodes and the residuals it sums exactly. `DensityEvaluator::Auto` switches to the binned evaluator
at kBinnedDensityMinResiduals = 2000 residuals; below that the exact sum costs at most a few
milliseconds and has no approximation error.

Host: {host_line(out)}.

| n | exact | binned | grid nodes | off the grid (exact sums) |
|---|---|---|---|---|
{chr(10).join(rows)}

"""


# (heading, section, the heading it follows), in the order of docs/BENCHMARKS.md.
SECTIONS = [
    ("Point-to-point ICP on 10⁴ points", section_voxel_icp, "ICP end to end"),
    ("One point-to-plane estimate", section_plane_estimate, "Point-to-point ICP on 10⁴ points"),
    ("One point-to-plane ICP iteration", section_plane_icp, "One point-to-plane estimate"),
    ("Density evaluators", section_density, "One point-to-plane ICP iteration"),
]


def splice(doc, title, text, after):
    """doc with its section `title` replaced by text, or text put after section `after`."""
    start = doc.find(f"\n## {title}\n")
    if start < 0:
        start = doc.find(f"\n## {after}\n")
        if start < 0:
            raise SystemExit(f"docs/BENCHMARKS.md has neither '## {title}' nor '## {after}'")
        end = doc.find("\n## ", start + 1)
        start = end = len(doc) if end < 0 else end + 1
    else:
        start += 1
        end = doc.find("\n## ", start)
        end = len(doc) if end < 0 else end + 1
    return doc[:start] + text + doc[end:]


def slope(x0, y0, x1, y1):
    return math.log(y1 / y0) / math.log(x1 / x0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default="build")
    ap.add_argument("--json-dir", default=None, help="where to keep the raw JSON (default: build)")
    ap.add_argument("--tool-reps", type=int, default=5)
    ap.add_argument("--only", action="append", choices=[t for t, _, _ in SECTIONS],
                    help="rerun this section alone and replace it in docs/BENCHMARKS.md")
    ap.add_argument("--reuse-json", action="store_true",
                    help="with --only: read speed_bench's JSON from an earlier run in --json-dir "
                         "instead of running it (to rewrite a section's text)")
    a = ap.parse_args()
    global REUSE_JSON
    REUSE_JSON = a.reuse_json and bool(a.only)
    jd = a.json_dir or os.path.join(ROOT, a.build)
    path = os.path.join(ROOT, "docs", "BENCHMARKS.md")
    if a.only:
        with open(path) as f:
            doc = f.read()
        for title, run, after in SECTIONS:
            if title in a.only:
                doc = splice(doc, title, run(a, jd), after)
        with open(path, "w") as f:
            f.write(doc)
        print(doc)
        return
    t0 = time.time()
    inter, cmd_inter = bench(a.build, "BM_Interleaved/", os.path.join(jd, "speed_interleaved.json"))
    huge, cmd_huge = bench(a.build, "BM_Interleaved/", os.path.join(jd, "speed_hugetlb.json"),
                           HUGETLB)
    nofault, cmd_nofault = bench(a.build, "BM_Interleaved/",
                                 os.path.join(jd, "speed_nofault.json"), NOFAULT)
    icp, cmd_icp = bench(a.build, "BM_IcpPaired", os.path.join(jd, "speed_icp.json"))
    times, iters, ratios, _, _ = tool_icp(a.build, a.tool_reps)
    sections = {title: run(a, jd) for title, run, _ in SECTIONS}
    wexe = os.path.join(ROOT, a.build, "bench", "weights_vs_exact")
    weights = subprocess.run([wexe], check=True, capture_output=True, text=True).stdout.strip()
    sexe = os.path.join(ROOT, a.build, "bench", "sampled_rounds")
    sampled = subprocess.run([sexe], check=True, capture_output=True, text=True).stdout.strip()
    pexe = os.path.join(ROOT, "bench", "speed", "profile_small_n.sh")
    profile = subprocess.run([pexe, a.build, "100", "10000"], check=True, capture_output=True,
                             text=True).stdout.strip()
    bexe = os.path.join(ROOT, a.build, "bench", "pairs_2e7")
    big = subprocess.run(["/usr/bin/time", "-v", bexe], check=True, capture_output=True, text=True)
    big_rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", big.stderr).group(1))
    big_ms = float(re.search(r"estimate_ms ([0-9.]+)", big.stdout).group(1))
    minutes = (time.time() - t0) / 60.0

    sizes = [150, 10000, 100000, 1000000]
    est = [("svd", "PCL SVD"), ("floor", "floor"), ("ls", "max_iterations = 0"),
           ("icp", "default (`Params::icp()`)"), ("params", "`Params{}`")]

    def table(runs):
        lines = ["| n | " + " | ".join(e[1] for e in est) + " | default / floor |",
                 "|---|" + "---|" * (len(est) + 1)]
        for n in sizes:
            c = runs[f"BM_Interleaved/{n}"]
            cells = [f"{c['svd_ms']:.3g} ms"]
            for k, _ in est[1:]:
                cells.append(f"{c[k + '_ms']:.3g} ms ({c[k + '_x_svd']:.2f}×)")
            lines.append(f"| {n:,} | " + " | ".join(cells) + f" | {c['icp_x_floor']:.2f}× |")
        return "\n".join(lines)

    def memory(runs):
        c = runs["BM_Interleaved/1000000"]
        return ", ".join(f"{name} {c[k + '_B_per_pair']:.1f}" for k, name in
                         [("svd", "PCL SVD"), ("ls", "max_iterations = 0"), ("icp", "default"),
                          ("params", "Params{}")])

    def errors(runs):
        c = runs["BM_Interleaved/1000000"]
        return ", ".join(f"{name} {c[k + '_err_deg']:.2g}°" for k, name in
                         [("svd", "PCL SVD"), ("icp", "default"), ("params", "Params{}")])

    s_icp = slope(1e4, inter["BM_Interleaved/10000"]["icp_ms"], 1e6,
                  inter["BM_Interleaved/1000000"]["icp_ms"])
    s_ls = slope(1e4, inter["BM_Interleaved/10000"]["ls_ms"], 1e6,
                 inter["BM_Interleaved/1000000"]["ls_ms"])
    c4, c5 = inter["BM_Interleaved/10000"], inter["BM_Interleaved/100000"]
    wmax = max(float(m.group(1)) for m in re.finditer(r"^\| [0-9]+ % \| \w+ \| ([0-9.]+) \|",
                                                       weights, re.M))
    pair = {int(k.split("/")[1]): v for k, v in icp.items() if k.startswith("BM_IcpPaired/")}
    million = icp["BM_IcpPairedMillion"]
    two = icp["BM_IcpPairedTwoPhase"]

    # The rounds' fixed costs at 10⁴ pairs from the profile (rank selections, convolution, spatial
    # median, bandwidth rule), as a time: their share of the default's no-fault time.
    fixed = ("valueOfRank", "convolveRows", "convolveLine", "spatialMedian", "ruleBandwidth")
    line4 = next((l for l in profile.splitlines() if l.startswith("- 10000 pairs")), "")
    share4 = sum(float(m.group(2)) for m in re.finditer(r"`([^`]+)` ([0-9.]+)%", line4)
                 if m.group(1) in fixed) / 100.0
    n4 = nofault["BM_Interleaved/10000"]
    fixed_ms = share4 * n4["icp_ms"]
    doc = f"""# Benchmarks

What the estimator costs against PCL's `TransformationEstimationSVD`, measured with the commands
below. Every ratio is taken within one run, with the compared estimators called in turn, because
the hosts differ (a page fault costs about 1.2 µs on one VM and 14 µs on another, which changes PCL's
time several-fold) and a VM's speed drifts. The targets are ratios, and the host that counts is the
one where PCL is fastest: the last table below is the setting in which no call pays page faults
(glibc keeps the freed memory and hands it out again), where PCL's SVD is fastest on this host.

Reproduce (about {minutes:.0f} minutes): build with `-DKDEREG_BUILD_BENCH=ON`, then

```sh
/usr/bin/python3 bench/speed/run_speed.py --build build
```

## Host

{cpu_model()}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d')}.

## One estimate: n pairs of `pcl::PointXYZ`, 10 % gross outliers

`{cmd_inter}`. Pairs: source uniform in a 2 m cube, target = T · source + N(0, 5 mm) per axis,
10 % of the targets replaced by points uniform in the cube. Median time per call (ratio to PCL's
SVD). The floor (bench/speed/floor_estimator.h) is not an estimator: it is the least work of three
reweighting rounds (seven vectorised passes, nearest-node density on a 64³ grid), a bound on what
any design can reach.

{table(inter)}

With huge pages for every heap allocation (`{cmd_huge}`):

{table(huge)}

With glibc's mmap threshold at 32 MiB and its trim threshold at 4 GiB, so that every call reuses
heap memory and pays no page faults (`{cmd_nofault}`):

{table(nofault)}

- Scaling of the default from 10⁴ to 10⁶ pairs: log-log slope {s_icp:.2f} (max_iterations = 0:
  {s_ls:.2f}).
- Peak heap per pair during one call at 10⁶ (the input clouds not counted): {memory(inter)} bytes.
  The default keeps one state byte per pair and its per-pair outputs (weights, residual norms,
  accepted flags: 16 bytes and a bit), plus the sample's copy and the density grid of its rounds,
  whose sizes do not grow with n.
- Rotation error at 10⁶: {errors(inter)}.
- 2·10⁷ pairs (`/usr/bin/time -v {os.path.relpath(bexe, ROOT)}`): one estimate of the default in
  {big_ms / 1000:.2f} s, maximum resident set {big_rss / 1024:.0f} MiB for the whole process, the two
  input clouds' 640 MB included.

## ICP end to end

`{cmd_icp}`: PCL's `IterativeClosestPoint` on cturtle (167,198 points, moved by 3° and 3 cm,
10 iterations forced, max correspondence distance 0.1 m), SVD and KDE runs alternated; `ratio` =
KDE time / SVD time, median.

| estimator inside ICP | one SVD run + one KDE run | ratio KDE / SVD |
|---|---|---|
"""
    labels = {0: "3 density rounds, no refit", 1: "default (`Params::icp()`)", 2: "`Params{}`"}
    for k in sorted(pair):
        v = pair[k]
        doc += f"| {labels.get(k, k)} | {v['real_time']:.0f} ms | {v['ratio']:.2f}× |\n"
    doc += f"""
The same on a 1,003,188-point cloud made from cturtle (every point and five copies moved by
N(0, 3 mm), seed 1; `BM_IcpPairedMillion`): ratio {million['ratio']:.2f}×, ICP iterations
SVD {million['svd_iterations']:.0f}, KDE {million['kde_iterations']:.0f}.

`pcl::IterativeClosestPointKDE` (robust phase, least-squares refinement, alignment score;
`BM_IcpPairedTwoPhase`) against PCL's SVD ICP on cturtle with the same move and distance, both run
to convergence (transformation epsilon 1e-8, at most 50 iterations), one SVD run + one subclass
run {two['real_time'] / 1000:.1f} s, ratio {two['ratio']:.2f}×; SVD stopped after {two['svd_iterations']:.0f}
iterations {two['svd_err_deg']:.2f}° from the truth, the subclass after {two['robust']:.0f} robust +
{two['refinement']:.0f} refinement iterations {two['err_deg']:.2f}° from it ({'refined' if two['refined_kept'] else 'robust'} pose kept,
scores {two['robust_score']:.4f} / {two['refined_score']:.4f}). On this dense cloud PCL's epsilon stops ICP
far from the truth and the refinement spends the iterations left creeping; the time per iteration
is the drop-in's (robust) or least squares' (refinement), see docs/ICP.md.

`kdereg_icp` with the docs/TOOLS.md command on cturtle, `--estimator svd` and kde alternated
{a.tool_reps} times (ICP time from `-v`):

| estimator | ICP time (median) | ICP iterations |
|---|---|---|
| svd | {statistics.median(times['svd']):.2f} s | {', '.join(map(str, sorted(iters['svd']))) or '?'} |
| kde (default) | {statistics.median(times['kde']):.2f} s | {', '.join(map(str, sorted(iters['kde']))) or '?'} |

Median of the paired ratios: {statistics.median(ratios):.2f}× (range {min(ratios):.2f}–{max(ratios):.2f}).

{''.join(sections[title] for title, _, _ in SECTIONS)}## Sampled density rounds

`{os.path.relpath(sexe, ROOT)}`: with the acceptance refit (`Params::icp()`, `Params{{}}`) and at
least 2048 usable pairs the density rounds run on the driver's stratified sample of 1024–2047 pairs
(`Params::sampled_rounds`, the default), and the acceptance rule, its refits and the adaptive loss
over all pairs; against rounds over all pairs (`sampled_rounds = false`) on the same pairs (σ = 0.5,
points in a 200-unit cube, uniform outliers; times: median of 5 calls each, called in turn):

{sampled}

The accepted sets are the same, and the transforms agree far inside 10⁻⁵ rad and 10⁻³ σ
(tests/core/test_pipeline.cpp, `SampledRoundsAgreeWithRoundsOverAllPairs`, asserts that bound; it
fails when the acceptance does not run over all pairs). At 10⁴ pairs the sample is about half of
the pairs, so the two cost about the same.

## Large-n density against the exact sum

`{os.path.relpath(wexe, ROOT)}`: n = 10⁴ pairs (σ = 0.5, points in a 200-unit cube), the large-n
passes' binned density against the exact O(n²) sum (`DensityEvaluator::Exact`). For
`Params::paper()` the density weights are the final weights: their largest difference, as a
fraction of the largest weight, and the transforms' difference; for the default `Params::icp()`
(density rounds on the sample, binned, against the exact density of all pairs) the transforms'
difference and the accepted counts.

{weights}

The weights differ by up to {100 * wmax:.1f} % of the largest (trilinear instead of tricubic
interpolation, and residuals outside the grid, which is the bulk's box plus one bandwidth, only keep
their self term), while the transforms agree to 10⁻⁶ rad and 2·10⁻⁴ σ with the paper's preset and
to rounding with the default, whose acceptance refit sees the same accepted set: the transform is
what the user gets, and tests/core/test_fast_density.cpp asserts it (1e-5 rad, 1e-3 σ).

## How the large-n estimate is built

From 2000 pairs on, the estimator reads the PCL clouds in place and makes one pass over the pairs
per step (docs/ARCHITECTURE.md, "Large-n passes"): a least-squares pass; the density rounds, two
passes each (binning; interpolation fused with the weighted fit's moments); one pass per
acceptance round (rule, refit moments and residual scatter together); for `Params{{}}` one pass per
reweighting of the adaptive loss. With the acceptance refit and from 2048 usable pairs the rounds'
passes run over the stratified sample, not over all pairs, so at 10⁶ pairs with 10 % outliers the
default makes 1 pass for least squares, 3 over all pairs for the acceptance, the residual norms,
and the rounds' fixed cost on the sample's 1024–2047 pairs; the floor makes 7 over all pairs on a fixed 64³
nearest-node grid. The acceptance rounds stop once at most 10⁻⁴ of the decisions change
(AcceptanceParams::settled_fraction).

What stays above PCL's SVD at small n is the rounds' fixed cost, which the sample bounds (its
1024–2047 pairs cost the same at any n from 2048 on) but does not remove. The sample's size is a
measured trade (docs/sample_size_tables.md): with 512–1023 pairs the default takes 2.46× PCL's SVD
at 10⁴ pairs (one thread) but fails in 563 of 1920 hard cases against 539 with 1024–2047
(the difference is at 50 % uniform outliers). `max_iterations = 0` is two passes (validity with the least-squares moments; the
residual norms): {c4['ls_x_svd']:.2f}× PCL's SVD at 10⁴ pairs. Beyond the passes each round has a
fixed cost that the SVD does not have: the bandwidth rule (the spatial median and the median
distance of the sampled residuals), the grid's box (medians and quantiles of about 1024), and the
convolution of the grid (about 3·10⁴ nodes at 10⁴ pairs, 3 axes × 13 taps per node); below 2000
pairs the exact density, O(n²) kernel evaluations per round. Where the default spends its time
(`bench/speed/profile_small_n.sh {a.build} 100 10000`: `perf record`, one thread; shares of the
samples, symbols above 2 %):

{profile}

At 10⁴ pairs the rank selections of the bandwidth rule and the grid's box (`valueOfRank`), the
convolution, the spatial median and the bandwidth rule are fixed costs of the three rounds:
{100 * share4:.0f} % of the one-thread profile, so about {fixed_ms:.2f} ms of the default's time in the no-fault setting, where 3× PCL's
SVD is {3 * n4['svd_ms']:.2f} ms and the two least-squares passes take {n4['ls_ms']:.3f} ms: these
alone use {100 * (fixed_ms + n4['ls_ms']) / (3 * n4['svd_ms']):.0f} % of a 3× budget, before the
rounds' passes, the acceptance and the page faults. At 100 pairs the exact kernel sums and the
spatial median are more than half of the time. Each of the three rounds needs at least one
bandwidth from order statistics of its residuals and one density of every residual, so these costs
are per round, not per pair; only fewer or cheaper rounds (a different estimator) would remove them.
"""
    with open(path, "w") as f:
        f.write(doc)
    print(doc)


if __name__ == "__main__":
    main()
