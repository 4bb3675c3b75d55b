#!/usr/bin/python3
# SPDX-License-Identifier: BSD-3-Clause
"""Figures of docs/ACCURACY.md from the CSVs bench/accuracy writes.

    /usr/bin/python3 bench/accuracy/plot_accuracy.py [DIR (docs/accuracy)]
"""
import csv
import sys
from collections import defaultdict

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

d = sys.argv[1] if len(sys.argv) > 1 else "docs/accuracy"

rows = list(csv.DictReader(open(f"{d}/paper_fig3.csv")))
fig, ax = plt.subplots(figsize=(6, 4))
for key in [k for k in rows[0] if k != "iterations"]:
    ax.plot([int(r["iterations"]) for r in rows], [float(r[key]) for r in rows], marker="o", label=key)
ax.set_xlabel("reweighting iterations")
ax.set_ylabel("mean test reconstruction error (mm)")
ax.set_title("Paper replica, Fig. 3 shape (default at 0 = consensus + refit)")
ax.legend()
fig.tight_layout()
fig.savefig(f"{d}/fig3_iterations.png", dpi=120)

sweep = defaultdict(dict)
for r in csv.DictReader(open(f"{d}/sweep.csv")):
    if r["metric"] == "rotation_deg":
        sweep[(int(r["n"]), r["kind"], r["method"])][float(r["fraction"])] = float(r["median"])
show = ["lse", "pcl_ransac", "tukey", "gnc_tls*", "welsch_pcl", "kde_paper", "kde_loo", "default",
        "high_breakdown"]
# (outlier kind, its 0 % cell, title): the depth-camera cells start from their own 0 % cell.
panels = [("gross", "gaussian", "gross outliers"), ("uniform", "gaussian", "uniform outliers"),
          ("clustered", "gaussian", "clustered outliers"),
          ("gross_depth", "depth", "gross, depth noise"), ("uniform_depth", "depth", "uniform, depth noise")]
for n in sorted({k[0] for k in sweep}):
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4), sharey=True)
    for ax, (kind, zero, title) in zip(axes, panels):
        for m in show:
            pts = dict(sweep.get((n, zero, m), {}))
            pts.update(sweep.get((n, kind, m), {}))
            xs = sorted(pts)
            ax.plot([100 * x for x in xs], [pts[x] for x in xs], marker=".", label=m)
        ax.set_yscale("log")
        ax.set_title(f"n = {n}, {title}")
        ax.set_xlabel("outlier fraction (%)")
    axes[0].set_ylabel("median rotation error (deg)")
    axes[-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(f"{d}/sweep_rotation_n{n}.png", dpi=100)
print("figures written to", d)
