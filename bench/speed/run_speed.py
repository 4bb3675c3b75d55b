#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Runs speed_bench (Google Benchmark) once and writes docs/BENCHMARKS.md and docs/figures/speed.png.

Usage: bench/speed/run_speed.py [--build build-speed] [--repetitions 5] [--filter REGEX]
       [--json existing.json]   (re-render from a saved run without running the benchmark)

Every number in the report comes from one invocation of the benchmark binary, so the ratios
compare timings taken under the same machine conditions. Times are medians over the repetitions.
Needs python3 with matplotlib (Debian: apt-get install -y python3-matplotlib).
"""
import argparse
import json
import math
import os
import platform
import subprocess
import sys
from collections import defaultdict

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def load_avg():
    try:
        with open("/proc/loadavg") as f:
            return f.read().split()[:3]
    except OSError:
        return ["?", "?", "?"]


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


# The 1e6 calls again with glibc's transparent huge pages for every heap allocation
# (GLIBC_TUNABLES=glibc.malloc.hugetlb=1, glibc >= 2.35): shows how much of each time is page faults.
HUGETLB = "glibc.malloc.hugetlb=1"
HUGETLB_FILTER = "BM_(PclSVD|KdeLeastSquares|KdeRounds3|KdeIcpPreset)/1000000/"


def run(build, reps, flt, tunables=""):
    exe = os.path.join(ROOT, build, "bench", "speed_bench")
    out = os.path.join(ROOT, build, "speed_bench_hugetlb.json" if tunables else "speed_bench.json")
    cmd = [exe, f"--benchmark_repetitions={reps}", "--benchmark_report_aggregates_only=true",
           "--benchmark_out_format=json", f"--benchmark_out={out}"]
    if flt:
        cmd.append(f"--benchmark_filter={flt}")
    env = dict(os.environ)
    if tunables:
        env["GLIBC_TUNABLES"] = tunables
    before = load_avg()
    shown = (f"GLIBC_TUNABLES={tunables} " if tunables else "") + " ".join(cmd)
    print("running:", shown, file=sys.stderr)
    subprocess.run(cmd, check=True, env=env)
    after = load_avg()
    with open(out) as f:
        data = json.load(f)
    data["kdereg_load"] = {"before": before, "after": after, "command": shown}
    with open(out, "w") as f:
        json.dump(data, f, indent=1)
    return data, out


def medians(data):
    """name -> {"ms": median real time in ms, counters...}"""
    res = {}
    unit = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}
    for b in data["benchmarks"]:
        if b.get("aggregate_name") != "median":
            continue
        name = b["run_name"].replace("/process_time/real_time", "").replace("/real_time", "")
        entry = {"ms": b["real_time"] * unit[b["time_unit"]]}
        for k, v in b.items():
            if k in ("peak_B_per_pair", "err_deg", "iterations", "pairs", "grid_nodes",
                     "exact_path", "ratio", "faults_per_call"):
                entry[k] = v
        res[name] = entry
    return res


def fmt_ms(ms):
    if ms < 0.1:
        return f"{ms * 1000:.1f} µs"
    if ms < 10:
        return f"{ms:.2f} ms"
    return f"{ms:.1f} ms"


def slope(m, name, n0, n1):
    a, b = m.get(f"{name}/{n0}"), m.get(f"{name}/{n1}")
    if not a or not b:
        return None
    return math.log(b["ms"] / a["ms"]) / math.log(n1 / n0)


def render(data, json_path):
    m = medians(data)
    load = data.get("kdereg_load", {})
    ctx = data.get("context", {})
    sizes = [100, 1000, 10000, 100000, 1000000]
    methods = [
        ("BM_PclSVD", "PCL SVD"),
        ("BM_KdeLeastSquares", "kdereg max_iterations=0"),
        ("BM_KdeRounds3", "kdereg 3 rounds (fast weights)"),
        ("BM_KdeRounds3Exact", "kdereg 3 rounds (exact KDE)"),
        ("BM_KdeDefault", "kdereg Params{} (point-pair defaults)"),
        ("BM_KdeIcpPreset", "kdereg Params::icp() (plugin default)"),
        ("BM_FloorRounds3", "floor: least work of 3 rounds (reference, not an estimator)"),
    ]
    L = []
    L.append("# Benchmarks (issue 5: speed)\n")
    L.append("Written by `bench/speed/run_speed.py` from one run of `speed_bench` (Google Benchmark, "
             "`bench/speed/speed_bench.cpp`); every ratio below compares timings of that same run. "
             "Times are medians of the repetitions (wall clock).\n")
    L.append(f"- machine: {cpu_model()}, {ctx.get('num_cpus', '?')} CPUs, "
             f"load average before/after the run: {' '.join(load.get('before', []))} / "
             f"{' '.join(load.get('after', []))}")
    L.append(f"- command: `{load.get('command', '?')}`; raw results: `{os.path.relpath(json_path, ROOT)}`")
    L.append("- build: `cmake -S . -B build-speed -DCMAKE_BUILD_TYPE=Release -DKDEREG_BUILD_BENCH=ON "
             "&& cmake --build build-speed -j2`, then `bench/speed/run_speed.py`")
    L.append("- pairs: n `pcl::PointXYZ` (float) sources uniform in a 2 m cube, targets = T·s + N(0, 5 mm) "
             "per axis, 10% of the targets replaced by gross errors uniform in the targets' cube; every "
             "estimator is called as `estimateRigidTransformation(src, tgt, T)`.")
    L.append("- `peak B/pair`: peak heap bytes allocated during one call above what was allocated "
             "before it (malloc wrapped in the benchmark binary, all threads), divided by n. The input "
             "clouds (32 B/pair) are not counted.")
    L.append("- `3 rounds (fast weights)`: Params{} with the consensus start and the acceptance refit off, "
             "i.e. the paper's iteration LSE → 3 × (residuals → bandwidth → density → weighted LSE) with "
             "`DensityEvaluator::Auto`. `Params{}` (the point-pair defaults) adds the accuracy "
             "study's consensus start and acceptance refit (robust_start.h); `Params::icp()` "
             "(TransformationEstimationKDE's default) has the refit but no consensus start, and a 2× bandwidth.")
    L.append("- `floor` (bench/speed/floor_estimator.h, session 9): not an estimator but the least work "
             "of the 1e6 target's computation, to bound it: the clouds read in place (float), a "
             "least-squares pass, then per round one pass counting every residual at its nearest node "
             "of a 64³ grid, a separable 13-tap Gaussian on the grid, and one pass computing every "
             "residual again with its node's density as weight into the weighted moments (7 passes "
             "over the pairs; vectorised, both cores, any summation order). It has no bandwidth rule, "
             "no outlier path, no interpolation, no validation and no thread-count determinism.\n")

    L.append("## Estimators against PCL's TransformationEstimationSVD\n")
    L.append("Time (ratio to PCL SVD in the same run) · peak B/pair · rotation error (deg)\n")
    hdr = "| n | " + " | ".join(t for _, t in methods) + " |"
    L.append(hdr)
    L.append("|" + "---|" * (len(methods) + 1))
    for n in sizes:
        base = m.get(f"BM_PclSVD/{n}")
        row = [f"{n:.0e}".replace("+0", "")]
        for key, _ in methods:
            e = m.get(f"{key}/{n}")
            if not e:
                row.append("—")
                continue
            r = f" ({e['ms'] / base['ms']:.2f}×)" if base and key != "BM_PclSVD" else ""
            row.append(f"{fmt_ms(e['ms'])}{r} · {e.get('peak_B_per_pair', float('nan')):.0f} B · "
                       f"{e.get('err_deg', float('nan')):.3f}°")
        L.append("| " + " | ".join(row) + " |")
    L.append("")

    L.append("`faults/call`: minor page faults per timed call (getrusage, all threads), the first "
             "touches of fresh pages: " + ", ".join(
                 f"{t} {m[f'{k}/1000000'].get('faults_per_call', float('nan')):.0f}"
                 for k, t in methods if f"{k}/1000000" in m) + " at n = 1e6.\n")
    huge = data.get("kdereg_hugetlb")
    if huge:
        hm = medians(huge)
        L.append("### Page faults: the 1e6 calls with transparent huge pages\n")
        L.append(f"Second invocation, same binary, right after the first: `{huge['command']}`. With "
                 "`glibc.malloc.hugetlb=1` glibc asks the kernel for 2 MiB pages for its heap, so a "
                 "call that touches fresh memory takes one fault per 2 MiB instead of per 4 KiB "
                 "(what a fault costs depends on the host: ≈ 14 µs on the AMD EPYC VM of sessions 3–8, "
                 "see the next line for this run).\n")
        pa, pb = m.get("BM_PclSVD/1000000"), hm.get("BM_PclSVD/1000000")
        if pa and pb and pa.get("faults_per_call", 0) > pb.get("faults_per_call", 0):
            per = (pa["ms"] - pb["ms"]) / (pa["faults_per_call"] - pb["faults_per_call"]) * 1000.0
            L.append(f"In this run PCL SVD's {pa['faults_per_call']:.0f} faults per call cost "
                     f"{pa['ms'] - pb['ms']:.1f} ms, ≈ {per:.1f} µs each.\n")
        L.append("| estimator | default heap | faults/call | huge pages | faults/call |")
        L.append("|---|---|---|---|---|")
        for key, label in methods:
            a, b = m.get(f"{key}/1000000"), hm.get(f"{key}/1000000")
            if a and b:
                L.append(f"| {label} | {fmt_ms(a['ms'])} | {a.get('faults_per_call', float('nan')):.0f} | "
                         f"{fmt_ms(b['ms'])} | {b.get('faults_per_call', float('nan')):.0f} |")
        a, b = hm.get("BM_PclSVD/1000000"), hm.get("BM_KdeRounds3/1000000")
        c = hm.get("BM_KdeIcpPreset/1000000")
        if a and b and c:
            L.append("")
            L.append(f"Against PCL SVD without its page faults the 1e6 ratios are {b['ms'] / a['ms']:.1f}× "
                     f"(3 rounds) and {c['ms'] / a['ms']:.1f}× (Params::icp()).")
        L.append("")

    L.append("## Hand-eye scale (core `kdereg::estimate`, n = 150, Matrix3Xd input)\n")
    L.append("| setting | time |")
    L.append("|---|---|")
    for arg, label in ((0, "Params{} (defaults: consensus start + 3 rounds + acceptance refit)"),
                       (1, "Params::paper()"), (2, "3 rounds, no consensus/refit")):
        e = m.get(f"BM_HandEye150/{arg}")
        if e:
            L.append(f"| {label} | {fmt_ms(e['ms'])} |")
    L.append("")

    L.append("## Density evaluators (residuals at the truth, leave-one-out, bandwidth by the default rule)\n")
    L.append("| n | exact O(n²) | binned | binned grid nodes | residuals on the exact path |")
    L.append("|---|---|---|---|---|")
    dn = sorted({int(k.split("/")[1]) for k in m if k.startswith("BM_Density")})
    for n in dn:
        ex, bi = m.get(f"BM_DensityExact/{n}"), m.get(f"BM_DensityBinned/{n}")
        L.append(f"| {n} | {fmt_ms(ex['ms']) if ex else '—'} | {fmt_ms(bi['ms']) if bi else '—'} | "
                 f"{bi.get('grid_nodes', 0):.0f} | {bi.get('exact_path', 0):.0f} |" if bi else
                 f"| {n} | {fmt_ms(ex['ms']) if ex else '—'} | — | — | — |")
    L.append("")
    L.append("`DensityEvaluator::Auto` switches to the binned evaluator at `kBinnedDensityMinResiduals` "
             "(fast_density.h), chosen from this table.\n")

    L.append("## ICP end to end (cturtle.pcd, 167,198 points, source moved by 3° and 3 cm)\n")
    L.append("`pcl::IterativeClosestPoint`, max correspondence distance 0.1 m, exactly the same number of "
             "iterations for both (epsilons disabled); the target's k-d tree is built outside the timing.\n")
    L.append("| estimator | time | ratio to SVD | iterations | rotation error |")
    L.append("|---|---|---|---|---|")
    svd = m.get("BM_IcpSVD")
    for key, label in (("BM_IcpSVD", "PCL SVD"), ("BM_IcpKde", "KDE, 3 rounds (fast weights)"),
                       ("BM_IcpKdePlugin", "KDE, Params::icp() (plugin default)"),
                       ("BM_IcpKdeDefault", "KDE, Params{} (point-pair defaults)")):
        e = m.get(key)
        if e:
            L.append(f"| {label} | {fmt_ms(e['ms'])} | {e['ms'] / svd['ms']:.2f}× | "
                     f"{e.get('iterations', 0):.0f} | {e.get('err_deg', float('nan')):.4f}° |")
    L.append("")
    L.append("The ratios above divide medians of separate runs; this VM's speed drifts by 10–30 % "
             "over minutes, so the targets use `BM_IcpPaired`: SVD and KDE ICP back to back in "
             "each repetition, the median of the per-repetition ratios:\n")
    L.append("| estimator | KDE / SVD, paired |")
    L.append("|---|---|")
    for arg, label in ((0, "KDE, 3 rounds (fast weights)"), (1, "KDE, Params::icp() (plugin default)"),
                       (2, "KDE, Params{} (point-pair defaults)")):
        e = m.get(f"BM_IcpPaired/{arg}")
        if e and "ratio" in e:
            L.append(f"| {label} | {e['ratio']:.2f}× |")
    L.append("")

    L.append("## Targets of issue 5\n")
    t = []

    def ratio(a, b):
        x, y = m.get(a), m.get(b)
        return x["ms"] / y["ms"] if x and y else None

    r3 = ratio("BM_KdeRounds3/1000000", "BM_PclSVD/1000000")
    rd = ratio("BM_KdeDefault/1000000", "BM_PclSVD/1000000")
    ri = ratio("BM_KdeIcpPreset/1000000", "BM_PclSVD/1000000")
    r0 = ratio("BM_KdeLeastSquares/1000000", "BM_PclSVD/1000000")
    ok = lambda c: "met" if c else "**not met**"
    if r3 is not None:
        t.append(f"| n = 1e6, 3 rounds with fast weights ≤ 1.0× PCL SVD | {r3:.2f}× | {ok(r3 <= 1.0)} |")
    if rd is not None:
        t.append(f"| n = 1e6, Params{{}} (with consensus start + refit) ≤ 1.0× PCL SVD | {rd:.2f}× | {ok(rd <= 1.0)} |")
    if ri is not None:
        t.append(f"| n = 1e6, Params::icp() (plugin default: 3 rounds + refit) ≤ 1.0× PCL SVD | {ri:.2f}× | {ok(ri <= 1.0)} |")
    if r0 is not None:
        t.append(f"| n = 1e6, max_iterations = 0 ≤ 0.2× PCL SVD | {r0:.2f}× | {ok(r0 <= 0.2)} |")
    rf = ratio("BM_FloorRounds3/1000000", "BM_PclSVD/1000000")
    if rf is not None and r3 is not None:
        t.append(f"| (bound) n = 1e6, floor of 3 rounds / PCL SVD; 3 rounds / floor | {rf:.2f}×; "
                 f"{r3 / rf:.1f}× | reference |")
    for key, label in (("BM_KdeRounds3", "3 rounds"), ("BM_KdeLeastSquares", "max_iterations = 0"),
                       ("BM_KdeDefault", "Params{}"), ("BM_KdeIcpPreset", "Params::icp()")):
        s = slope(m, key, 10000, 1000000)
        if s is not None:
            t.append(f"| log-log slope 1e4 → 1e6 ≤ 1.1 ({label}) | {s:.2f} | {ok(s <= 1.1)} |")
    for key, label in (("BM_KdeRounds3", "3 rounds"), ("BM_KdeLeastSquares", "max_iterations = 0"),
                       ("BM_KdeDefault", "Params{}"), ("BM_KdeIcpPreset", "Params::icp()")):
        e = m.get(f"{key}/1000000")
        if e:
            p = e.get("peak_B_per_pair", float("nan"))
            t.append(f"| peak extra memory ≤ 100 B/pair at 1e6 ({label}) | {p:.0f} B | {ok(p <= 100)} |")
    he = m.get("BM_HandEye150/0")
    if he:
        t.append(f"| n = 150, full default estimate ≤ 100 µs | {he['ms'] * 1000:.0f} µs | {ok(he['ms'] <= 0.1)} |")
    he2 = m.get("BM_HandEye150/2")
    if he2:
        t.append(f"| n = 150, 3 rounds without consensus/refit ≤ 100 µs | {he2['ms'] * 1000:.0f} µs | {ok(he2['ms'] <= 0.1)} |")
    for arg, label in ((0, "3 rounds"), (1, "Params::icp()"), (2, "Params{}")):
        e = m.get(f"BM_IcpPaired/{arg}")
        if e and "ratio" in e:
            r = e["ratio"]
            t.append(f"| ICP end to end ≤ 1.2× SVD ({label}; paired runs) | {r:.2f}× | {ok(r <= 1.2)} |")
    L.append("| target | measured | |")
    L.append("|---|---|---|")
    L.extend(t)
    L.append("")
    L.append("### Where the targets stand (sessions 3–9)\n")
    L.append("Sessions 3–8 measured on an AMD EPYC VM (Zen 5, AVX-512) whose page faults cost ≈ 14 µs "
             "each; session 9 on an Intel Xeon VM (AVX-512, 2 MiB L2 per core, 480 MiB L3) where they "
             "cost ≈ 1.2–1.4 µs (two runs). PCL's SVD estimator and PCL's ICP are dominated by fresh memory at large n, "
             "so the ratios of the targets moved between the two hosts with no change of kdereg (see the "
             "session 9 bullet).\n")
    L.append("- **n = 1e6, 3 rounds / Params::icp() ≤ 1.0× PCL SVD**: session 3 reworked the binned "
             "evaluator (src/fast_density.cpp): one parallel classification pass (a flag byte per "
             "residual and the exact path's candidates with their cells), binning in fixed point with "
             "one index range per thread (integer sums, so the grid is the same for any thread count "
             "and each residual is read once; before, every thread scanned all residuals for its z "
             "slab), a parallel bulk-box shrink, no libm floor, and an exact-path cell list of 16 "
             "instead of 88 bytes per candidate, run before the grid exists. Measured in one process "
             "alternating with the session-2 library (a probe: 1e6 residuals N(0, 5 mm) per axis, "
             "every 10th uniform in a 2 m cube; 21 calls each, medians): bandwidth ×2 (Params::icp()) 61–75 → 45–59 ms, "
             "bandwidth ×1 64–70 → 59–61 ms. End to end at 1e6: 3 rounds 2.16× → 1.31×, "
             "Params::icp() 2.37× → 1.33× PCL SVD (this run). What is left, per density call at "
             "bandwidth ×1: interpolation ≈ 21 ms (64 grid reads per residual), binning ≈ 16 ms (one "
             "thread: below 2 residuals per grid node a second grid costs more than it saves), exact "
             "path ≈ 11 ms for the 1e5 outliers. This VM's page faults cost ≈ 14 µs each (8 MB of "
             "fresh zeroed memory: 22–30 ms; reused heap: 0.15 ms), so timings swing by 30% with "
             "glibc's heap reuse between calls: PCL SVD itself measured 168 ms in session 2 and 231 ms "
             "here. Next: a float grid and cubic weights from a table (interpolation), and reuse of "
             "per-call buffers across the rounds of one estimate.")
    L.append("- **n = 150 ≤ 100 µs** (session 5): the exact density now sums one vectorised kernel "
             "(src/gaussian_kernel.h: exp(−q/2) by range reduction and a degree-12 polynomial, "
             "within 3 ulp of libm, no branch, so GCC vectorises it; compiled for SSE2 and, picked "
             "at load time, for x86-64-v3 with FMA) and the consensus start fits its 3-pair samples "
             "in closed form (`fitThreePairs`, Horn's coplanar case: the least-squares fit up to "
             "rounding, with an exact degeneracy test) instead of a 3×3 SVD and eigen solver. "
             "Exact density at n = 250: 0.15 ms (libm, session 4) → 0.115 ms (AVX2 without FMA) → "
             "0.06 ms (AVX2 + FMA). Params{} at n = 150: session 4 387–398 µs, now 228–276 µs over "
             "three runs of session 5 (this run's figure is in the table above); 3 rounds "
             "225–233 → 130–143 µs. "
             "Profile of Params{} after the change (perf): kernel rows 24 %, consensus scoring 13 %, "
             "moment accumulation of the weighted fits 12 %, the fits' degeneracy checks (3×3 "
             "eigen solver) 9 %, the acceptance rule 9 %, 3×3 SVDs 9 %. So ≈ 60 µs are the 3 "
             "density rounds (one density of 150 residuals ≈ 18 µs: 11,175 kernel values at "
             "≈ 1.6 ns) and ≈ 150 µs the consensus start's ≥ 50 samples plus an acceptance loop of "
             "weighted fits for every new best, and the final acceptance refit. 100 µs would need "
             "fewer refinements in the consensus start, whose sample count is set from each "
             "refinement's inlier count (a change of the algorithm, not of its speed) — not done. "
             "With FMA the kernel values can differ in the last bit between machines with and "
             "without AVX2 (same results for every run and thread count on one machine).")
    L.append("- **1e6, session 5**: three runs of this session's build gave 3 rounds 1.31–1.67× "
             "and Params::icp() 1.33–1.82× PCL SVD (e.g. 252 and 335 ms for the same binary, "
             "minutes apart); an A/B against session 4's build in one sitting showed no difference "
             "beyond that drift (3 rounds 273/260 ms old vs 252/335 new; paired ICP ratio "
             "Params::icp() 1.21× old vs 1.19× new). So the 1e6 and ICP figures move by ±20 % with "
             "the VM's state; the ICP target now uses paired runs (table above). In ICP the "
             "binned evaluator's exact path for residuals outside the bulk box (`exactOutside`) "
             "takes ≈ 6.7 % of a paired SVD + KDE run, most of KDE's overhead there: the next "
             "thing to speed up for the 1.2× target.")
    L.append("- **Session 6** (A/B = the previous and the new binary alternated in one sitting, "
             "medians of 5–9 repetitions each): (1) ICP: a replay of the 10 estimator calls of "
             "the cturtle ICP run (`build-speed/bench/icp_replay`: records the correspondences, then times `kdereg::estimate` "
             "on each) showed the first call at 430 ms against ~68 ms for the others: after the "
             "first weighted round ~10⁴ residuals of a surface patch moved as a whole sat outside "
             "the MAD bulk box and went to the exact path, whose cost is quadratic in such a "
             "cluster (150–200 ms per density). The bulk box now grows towards the subsample's "
             "0.5 %/99.5 % quantiles while the grid keeps ≤ 1 node per residual "
             "(`BinnedDensityOptions::grow_tail`, `grow_nodes_per_residual`; test "
             "FastDensity.DenseDisplacedClusterIsBinnedNotSummedExactly): first call 430 → 81–91 ms, "
             "the other nine 68 → 61 ms, 10 calls 1.05 → 0.64 s; paired ICP ratio (5 repetitions, "
             "growth alone) 1.21× → 1.17×, with all of session 6 in the run of record (table "
             "above). A budget of 2 nodes per residual was measured too: the same ICP gain, but "
             "at 1e6 it grows the grid over the uniform outliers (no gain there) to 101–102 B/pair, "
             "over the memory target; with 1 node per residual they move by < 2 B/pair "
             "(Params::icp() at 1e6 93 → 95 B/pair, at 1e5 97 → 97). (2) The "
             "exact path reads the candidates' scaled coordinates from a copy in bucket order "
             "(made after the sort, 24 B per candidate) and runs the queries in that order, with "
             "a bucket-occupancy bitset: bit-identical weights (hash of all weights compared, 1 "
             "and 2 threads); 1e6 density 78.6–89.7 → 78.5–83.6 ms with the coordinates inside "
             "40 B candidates, a version that raised Params::icp()'s peak at 1e5 from 97 to 105 "
             "B/pair (the candidates exist twice during the sort), so the copy is now made after "
             "it. (3) The spatial median of "
             "the isotropic bandwidth rule takes safeguarded Newton steps (Weiszfeld's step when a "
             "Newton step goes uphill, then Vardi–Zhang's test at the nearest sample): 4–6 passes "
             "instead of 12–21, and converged to rounding where Weiszfeld's step-size stop left "
             "~1e-8 relative error in h (tests SelectBandwidth.IsotropicScaleUsesTheConverged"
             "SpatialMedian, SpatialMedianOnASampleIsFoundExactly): selectBandwidth at n = 150 "
             "21 → 6.4 µs; hand-eye 3 rounds 132–149 → 95–97 µs (**≤ 100 µs met**), paper "
             "133–152 → 102–114 µs. Studies rerun: accuracy tables change in the 6th digit of "
             "kde_loo/kde_paper cells only, ICP basin counts identical. (4) fitRigid's spread test "
             "skips the 3×3 eigen solver when a proven sufficient condition holds (e₂ > (3 r² + "
             "10⁻¹³) T², see src/rigid_fit.cpp; same decisions, test FitRigid.SpreadDecisions"
             "FollowTheEigenvalueRule): Params{} at n = 150 221–223 → 199–206 µs (4 alternations). "
             "Tried and not kept: binning and interpolation in z-slab order through an index list "
             "(bit-identical, but 1e6 density 60 → 140–151 ms: every residual read through the "
             "index is a cache miss, more than the grid locality saves), and binning split over "
             "threads by z layers with every thread reading all residuals (62–75 ms vs 63–82 ms, "
             "no gain).")
    L.append("- **Session 7** (A/B as in session 6). (1) **What PCL SVD's time at 1e6 is**: the "
             "page-fault counter (`faults/call`, getrusage) shows PCL SVD touching ≈ 11.7k fresh "
             "4 KiB pages per call at 1e6 (≈ 46 MB: the 3×N copies and umeyama's temporaries), "
             "kdereg 0–4k (0 in a probe, ≈ 2k = 8 MB for 3 rounds in the run of record: glibc "
             "keeps most of kdereg's buffers in its heap between calls). With glibc's transparent "
             "huge pages (`GLIBC_TUNABLES=glibc.malloc.hugetlb=1`, table \"Page faults\" above: "
             "221 → 33 ms in the run of record, 176 → 32.5 ms in a probe, 23 faults per call) PCL "
             "SVD's time falls by 80–85 % while kdereg's moves only within the VM's drift. So the issue's premise (150 ms from copying into 3×N "
             "matrices) is the page faults of those copies, at ≈ 14 µs each on this VM, and the "
             "1e6 ≤ 1.0× target compares kdereg's compute with PCL's page faults: against PCL SVD "
             "without them (32 ms) kdereg's 3 rounds are ≈ 9× and max_iterations = 0 (22–24 ms) "
             "≈ 0.7×. A 3-round estimate makes 3 density passes over all residuals on top of least "
             "squares' pass, and their binning and 64-read interpolation alone measure ≥ 3 × 23 ms "
             "at 1e6 (below): with cheap page faults ≤ 1.0× is out of reach for this design, and "
             "here it needs the whole 3-round estimate below PCL's ≈ 140 ms of faults. "
             "(2) Large-n passes on both cores: the acceptance rule and its residual scatter in "
             "fixed blocks of 16384 pairs (block sums added in order: the same for any thread "
             "count; one block, i.e. the plain serial loop, up to 16384 pairs, so the hand-eye "
             "scale and both studies are bit-identical), the residual vectors and the final "
             "residual norms in parallel, and fitRigid's moment pass without per-pair coordinate "
             "checks (a block whose sums come out non-finite is summed again with checks: the same "
             "errors, test FitRigid.ReportsTheFirstBadPairInAnyBlock) and with symmetric second "
             "moments by their upper triangles. Probe at 1e6 (Params::icp(), 3 alternations): "
             "acceptance refit 78–93 → 57–67 ms, weighted fits 17–18 → 13–18 ms, residual "
             "passes 9–10 → 6 ms; n = 150 unchanged (Params{} 249–262 µs old vs 200–257 new, "
             "4 alternations). (3) classify()'s per-thread candidate vectors had their headers on "
             "one cache line, written by every push_back (the second thread gave no speed-up): "
             "now filled as locals, classify 7.5–8.8 → 4.0–5.0 ms. (4) The exact path's "
             "occupancy test had one bit per hash bucket at a load factor of ~0.8, so most empty "
             "neighbour cells of an isolated outlier hit a bucket of other cells, two cache misses "
             "each; a filter of 16 bits per candidate on a second hash of the cell: exact path "
             "12.6–13.8 → 10.5–11.4 ms per density call. (3) and (4) keep the weights "
             "bit-identical (hash of all weights at n = 3000, 1e5 and 4e5, 10 % and 40 % outliers, "
             "bandwidth ×1 and ×2, 1 and 2 threads), and the accuracy sweep and the ICP basin "
             "study, rerun, reproduce every number. End to end (speed_bench old/new alternated, 3 "
             "repetitions each, PCL SVD 229–242 ms in that sitting): Params::icp() at 1e6 424/426 "
             "→ 376/380 ms, 3 rounds unchanged within the drift (382/389 vs 373/395 ms); "
             "`icp_replay` (the 10 calls of the cturtle ICP, Params::icp()) 610/651 → 544/588 ms. "
             "(5) The consensus start refines a new best hypothesis only when the loop next "
             "consults its sample count, which it does only once min_samples (50) are drawn: the "
             "same samples, stopping rule and result (accuracy sweep rerun: every result "
             "identical), but 1.02–1.03 refinements per call instead of 4.5–4.7 (n = 150, 10 % "
             "or 30 % gross errors, 200 seeds). Hand-eye Params{} at n = 150 210–214 → 142–176 µs "
             "(speed_bench, 2 alternations; probe 254–258 → 176–181 µs); the accuracy study's "
             "mean time per call of the default at n = 150 (all its conditions) 1.08 → 0.52 ms. "
             "Still above 100 µs: the 3-round estimate alone (no consensus start, no refit) takes "
             "93–135 µs in this session's runs (93–118 µs in A/B sittings, 135 µs in one run of "
             "record; session 6: 92–96 µs), so a default that adds a consensus start and a refit to them cannot reach "
             "100 µs on this VM without dropping a stage or a round, which is the accuracy "
             "study's decision, not a speed-up. "
             "Tried, not kept: a float grid for the interpolation (converted in place after the "
             "convolution: interpolation 22–28 ms against 22–26, no gain, and an isolated residual "
             "would keep a density of ~10⁻⁷ of its self term instead of exactly 0, which "
             "FastDensity.SelfContributionIsRemovedExactly catches); a software prefetch of the "
             "next residuals' 16 grid rows (interpolation 18–21 → 20–28 ms); transparent huge "
             "pages advised (madvise) on kdereg's own large buffers (no change: kdereg takes no "
             "page faults between calls). Where 1e6 stands, per density call: classify 4–5, "
             "exact path 8–11, binning 6 (bandwidth ×2, two threads) or 16–21 ms (×1, one thread: "
             "a second grid would cost 9.7 B/pair, and the peak is 98.8 of the 100 allowed), "
             "convolution 1–5, interpolation 17–34 ms (64 grid reads per residual, in input "
             "order); three of them, plus ≈ 25 ms of passes per estimate and, for "
             "Params::icp(), 57–67 ms of acceptance refit.")
    L.append("- **Session 8** (A/B as in session 6; every change keeps every value: FNV hash of all "
             "binned weights as in session 7 and of T and the weights of estimate() at n = 150, "
             "3000, 2·10⁴ and 10⁵ for Params::icp(), Params{} and Params::paper() with 1 and 2 "
             "threads, old vs new library; accuracy sweep and ICP basin study rerun: every result "
             "and figure identical). The development VM is an AMD EPYC with AVX-512 (Zen 5 flags). "
             "One macro, `KDEREG_TARGET_CLONES` (src/target_clones.h), compiles the hot loops for "
             "SSE2, x86-64-v3 and x86-64-v4, picked at load time: the exact density's kernel rows "
             "(now with their sum and the symmetric tail add in the same cloned function), the "
             "consensus start's residuals and scores, the acceptance rule, the weighted fit's "
             "moment pass, and the binned evaluator's deposits and tricubic interpolation (both "
             "rewritten as branch-free loops over blocks, grid values gathered). Their files are "
             "built with -ffp-contract=off (no FMA in the clones, so every clone gives the "
             "baseline's values; the kernel rows keep theirs), and the rewritten residual loops "
             "spell Eigen's summation order (checked bit for bit on 2·10⁷ random pairs). Exact "
             "density at n = 250 0.066 → 0.040 ms, n = 1000 1.03 → 0.58 ms. Hand-eye n = 150 "
             "(alternated medians): Params{} 139 → 95 µs, 3 rounds 94 → 76 µs, paper 102 → 68 µs; "
             "the accuracy sweep's wall time 141 → 80 s, its mean time per call of the default at "
             "n = 150 0.52 → 0.29 ms. A trap found on the way: the AVX-512 clone calling a baseline "
             "(SSE) helper for its sum made the following SSE code slow (Params{} 172 µs against "
             "130 with the helper inlined). At 1e6 (phase probe, bandwidth ×1): binning 14–15 → "
             "10–11 ms, interpolation 21–30 → 17–22 ms per density call; BM_DensityBinned/1e6 "
             "60–82 → 55–61 ms. Session 8's run of record: Params{} at n = 150 98.7 µs (met, "
             "borderline: the VM's phase moves the same binary between 94 and 110 µs; a run an hour "
             "earlier gave 109 µs), 3 rounds 67 µs; at 1e6 3 rounds 1.41×, Params::icp() 1.19× "
             "PCL SVD (216 ms). There kdereg's own page faults showed: 3 rounds took 5329 faults "
             "per call (≈ 21 MB that glibc had returned to the kernel after the previous call; "
             "Params::icp() 1953), and with huge pages (0 faults) the same calls took 222.8 ms "
             "instead of 305.6. Buffers kept across calls would save that, but the plugin's "
             "estimator is shared between threads (documented as safe) and kdereg::estimate() is "
             "a free function: a workspace in the API, not done. Tried, not "
             "kept: splitting the grid's z planes between the threads (each thread computes every "
             "deposit and adds those in its planes: no second grid, same values) 44.7 → 52.7 ms "
             "(a branch on the slab per residual). At 1e6 the second thread idles in libgomp's "
             "spin for ≈ 16 % of the CPU samples (serial binning at bandwidth ×1, serial set-up), "
             "and the interpolation's 64 grid reads per residual in input order are memory-bound.")
    fl, pc, k3, ki = (m.get(f"{k}/1000000") for k in ("BM_FloorRounds3", "BM_PclSVD",
                                                       "BM_KdeRounds3", "BM_KdeIcpPreset"))
    if fl and pc and k3 and ki:
        he0, he2 = m.get("BM_HandEye150/0"), m.get("BM_HandEye150/2")
        ip0, ip1 = m.get("BM_IcpPaired/0"), m.get("BM_IcpPaired/1")
        isvd = m.get("BM_IcpSVD")
        ls = m.get("BM_KdeLeastSquares/1000000")
        L.append("- **Session 9: a second host, the floor, and why the remaining targets wait for a "
                 "decision.** (1) **The host changed** (an Intel Xeon VM instead of session 8's AMD EPYC), "
                 f"and with it the baseline: PCL SVD at 1e6 {fmt_ms(pc['ms'])} here with "
                 f"{pc.get('faults_per_call', 0):.0f} page faults per call, 216 ms with the same faults "
                 f"there; ICP with PCL's SVD {fmt_ms(isvd['ms']) if isvd else '?'} here, 6884 ms there. "
                 "The run of record of session 8's code on this host (the first run of this session) gave: "
                 "1e6 3 rounds 6.74×, Params::icp() 6.91×, max_iterations = 0 0.77×, n = 150 Params{} "
                 "118 µs, ICP paired 1.38× / 1.47× / 2.18× — where session 8's host gave 1.41×, 1.19×, "
                 "0.11×, 98.7 µs and 1.06× / 1.11× / 1.24×. The ICP and n = 150 targets that were met "
                 "there are missed here, for the same code: the targets' status is a property of the "
                 "host as much as of kdereg. "
                 "(2) **Changes, every value unchanged** (FNV hash of fitRigid and estimate() for four "
                 "presets, n = 5 to 4·10⁵, 1 and 2 threads, old vs new; rigid_fit.cpp also built for "
                 "x86-64, v3 and v4 alone: old = new for each): the weighted fit's 28 moment sums "
                 "in 7 four-lane vectors, each lane the same product in the same order as its scalar "
                 "sum (the scalar loop ran at ≈ 18 ns per pair on this Xeon, compute-bound); the "
                 "block passes deal their blocks round-robin (ICP's 1.66·10⁵ pairs are 11 blocks, and the "
                 "contiguous split gave one thread 6 of them: 98k against 68k pairs); the accepted "
                 "pairs' weights and estimate()'s count of finite pairs on both threads; the exact "
                 "density's kernel rows in whole vectors (inputs and row buffer padded by 8 zeros: no "
                 "scalar remainder, whose kernels each wait on the polynomial's 13-step chain). A/B (old "
                 "and new binaries alternated, medians): max_iterations = 0 at 1e6 35.2 → 29.0 ms, "
                 "icp_replay (the 10 calls of the cturtle ICP, Params::icp()) 555–701 → 524–588 ms; "
                 "the padded rows: n = 150 Params{} 114 → 107 µs, 3 rounds 70.3 → 67.9 µs. A fit-only "
                 "probe (ns per pair at 10⁵, each clone's -march alone): scalar sums 8.5 (SSE2) / 8.3 "
                 "(AVX2) / 10.9 (AVX-512), four-lane vectors 16.4 / 7.9 / 8.6 (kept), eight-lane "
                 "vectors 7.9 / 13.8 / 7.4 (not kept: AVX2 machines would lose). Tried, not kept: no "
                 "branch on zero weights in the moment pass (n = 150 Params{} 109 → 115 µs). "
                 f"This run: max_iterations = 0 {fmt_ms(ls['ms']) if ls else '?'}, n = 150 Params{{}} "
                 f"{he0['ms'] * 1000:.0f} µs and 3 rounds {he2['ms'] * 1000:.0f} µs, ICP paired "
                 f"{ip0['ratio']:.2f}× / {ip1['ratio']:.2f}×. Three runs of record in this session "
                 "(the first on session 8's code, the others on this session's two stages) gave n = 150 "
                 "Params{} 118, 108 and 122 µs, 3 rounds 73, 70 and 69 µs, ICP paired Params::icp() "
                 "1.47×, 1.42× and 1.45×: the VM's phase moves a run by ±7 %, more than any one change "
                 "of this session. " if he0 and he2 and ip0 and ip1 and 'ratio' in ip0 and 'ratio' in ip1 else "")
        L.append("- **Session 9: the floor** (bench/speed/floor_estimator.h, the table's last column) "
                 "bounds what any implementation of the 1e6 target's computation could reach here: "
                 f"{fmt_ms(fl['ms'])} = {fl['ms'] / pc['ms']:.2f}× PCL SVD, for seven vectorised passes "
                 "over the pairs on both cores and a nearest-node density (which would miss the 1% "
                 "weight-error target; the tricubic interpolation that meets it reads 64 grid nodes per "
                 "residual instead of 1). kdereg's 3 rounds take "
                 f"{k3['ms'] / fl['ms']:.1f}× the floor and Params::icp() {ki['ms'] / fl['ms']:.1f}×: "
                 "the bandwidth rule, the bulk box and the exact path for gross errors, the tricubic "
                 "interpolation, the fixed-point (thread-count independent) binning, the double copy of "
                 "the input and its validation. Meeting ≤ 1.0× here needs the whole large-n path "
                 f"within {pc['ms'] / fl['ms']:.2f}× of the floor, and max_iterations = 0 ≤ 0.2× needs "
                 f"≤ {0.2 * pc['ms']:.1f} ms, about two passes over the pairs, where the plugin's copy into "
                 "3×N doubles, the finite-pair count, the fit, the target spread and the residual norms "
                 "are five: a different design of the large-n path (float pairs read in place, residuals "
                 "recomputed inside the binning and interpolation passes, moments accumulated in the "
                 "interpolation pass, per-pair outputs on request), which changes the core's 3×N double "
                 "interface and every large-n value — a team decision, not a speed-up. Issue 5 is "
                 "reported blocked on it and on the choice of reference host (closing note of session 9).")
    L.append("- **Params{} at 1e6** (≈ 10×): the consensus start evaluates all n residuals for each of "
             "≥ 50 samples; a subsampled preemptive score would cut it (not done). ICP uses "
             "Params::icp(), which has no consensus start; Params{} inside ICP is not a target.\n")
    L.append("The accuracy target (fast vs exact weights at n = 1e4, 0% and 30% uniform outliers) is a "
             "test, not a timing: `tests/core/test_fast_density.cpp` (`FastDensity/BinnedVsExact.*`).\n")
    L.append("![speed](figures/speed.png)\n")
    return "\n".join(L), m


def plot(m, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    series = defaultdict(list)
    for name, e in m.items():
        if "/" not in name:
            continue
        key, n = name.split("/", 1)
        if key.startswith("BM_Pcl") or key.startswith("BM_Kde") or key.startswith("BM_Floor"):
            series[key].append((int(n), e["ms"]))
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    labels = {"BM_PclSVD": "PCL SVD", "BM_KdeLeastSquares": "kdereg max_iterations=0",
              "BM_KdeRounds3": "kdereg 3 rounds (fast weights)",
              "BM_KdeRounds3Exact": "kdereg 3 rounds (exact KDE)",
              "BM_KdeDefault": "kdereg Params{}", "BM_KdeIcpPreset": "kdereg Params::icp()",
              "BM_FloorRounds3": "floor (reference: least work of 3 rounds)"}
    for key, pts in sorted(series.items()):
        pts.sort()
        ax[0].loglog([p[0] for p in pts], [p[1] for p in pts], "o-", label=labels.get(key, key))
    ax[0].set_xlabel("pairs n")
    ax[0].set_ylabel("time per estimate (ms, median)")
    ax[0].grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize=8)
    ax[0].set_title("estimateRigidTransformation, 10% gross outliers")
    dens = defaultdict(list)
    for name, e in m.items():
        if name.startswith("BM_Density"):
            key, n = name.split("/", 1)
            dens[key].append((int(n), e["ms"]))
    for key, pts in sorted(dens.items()):
        pts.sort()
        ax[1].loglog([p[0] for p in pts], [p[1] for p in pts], "o-",
                     label={"BM_DensityExact": "exact O(n²)", "BM_DensityBinned": "binned"}[key])
    ax[1].set_xlabel("residuals n")
    ax[1].set_ylabel("density evaluation (ms, median)")
    ax[1].grid(True, which="both", alpha=0.3)
    ax[1].legend(fontsize=8)
    ax[1].set_title("density evaluators")
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default="build-speed")
    ap.add_argument("--repetitions", type=int, default=5)
    ap.add_argument("--filter", default="")
    ap.add_argument("--json", default="")
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "BENCHMARKS.md"))
    a = ap.parse_args()
    if a.json:
        with open(a.json) as f:
            data = json.load(f)
        json_path = a.json
    else:
        data, json_path = run(a.build, a.repetitions, a.filter)
        if not a.filter:
            huge, _ = run(a.build, a.repetitions, HUGETLB_FILTER, HUGETLB)
            data["kdereg_hugetlb"] = {"benchmarks": huge["benchmarks"],
                                      "command": huge["kdereg_load"]["command"]}
    keep = os.path.join(ROOT, "docs", "figures", "speed_bench.json")
    os.makedirs(os.path.dirname(keep), exist_ok=True)
    if os.path.abspath(json_path) != os.path.abspath(keep):
        with open(keep, "w") as f:
            json.dump(data, f, indent=1)
    text, m = render(data, keep)
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, a.out)
    plot(m, os.path.join(ROOT, "docs", "figures", "speed.png"))
    print(f"wrote {a.out} and docs/figures/speed.png", file=sys.stderr)


if __name__ == "__main__":
    main()
