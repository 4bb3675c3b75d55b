#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Turns icp_basin's CSV into Markdown tables (stdout) and, with --plots DIR, PNG curves.

usage: report.py results.csv [--plots docs/figures]

Tables: one per data set and condition, rows = estimator x rejectors, columns = offset bins,
cells = successes / runs in percent. The target check marks a KDE row that misses a target of
the study (docs/ICP.md; clean: >= SVD in every bin; outliers / overlap: > SVD and > Welsch in every bin where
SVD < 95 %, or 100 %, which cannot be exceeded); a summary of the misses per KDE row comes
first. The `oracle` row (ground-truth outlier mask) is a reference and has no target. Plotting needs matplotlib (python3-matplotlib); the tables do not.
"""
import csv
import sys
from collections import OrderedDict, defaultdict


def load(path):
    cells = defaultdict(dict)  # (dataset, condition) -> {(estimator, rejectors): {bin: (ok, n)}}
    bins = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            key = (r["dataset"], r["condition"])
            row = (r["estimator"], int(r["rejectors"]))
            b = int(r["bin"])
            cells[key].setdefault(row, {})[b] = (int(r["successes"]), int(r["runs"]))
            bins[b] = "%s-%s deg / %s-%s %%" % (r["rot_lo_deg"], r["rot_hi_deg"],
                                                r["trans_lo_pct"], r["trans_hi_pct"])
    return cells, OrderedDict(sorted(bins.items()))


def target_misses(condition, rows, est, rej, bins):
    """Bins in which KDE row (est, rej) misses its target."""
    misses = []
    svd = rows.get(("svd", rej))
    welsch = rows.get(("welsch", rej))
    if svd is None:
        return misses
    for b in bins:
        k = rows[(est, rej)][b][0] / rows[(est, rej)][b][1]
        s = svd[b][0] / svd[b][1]
        if condition == "clean":
            if k < s:
                misses.append(b)
        elif s < 0.95:
            w = welsch[b][0] / welsch[b][1] if welsch else -1
            # 100 % cannot be exceeded: a KDE row at 100 % meets the target even when Welsch ties.
            if not (k >= 1.0 or (k > s and k > w)):
                misses.append(b)
    return misses


def main():
    args = sys.argv[1:]
    if not args:
        print(__doc__, file=sys.stderr)
        return 2
    plots = None
    if "--plots" in args:
        i = args.index("--plots")
        plots = args[i + 1]
        del args[i:i + 2]
    cells, bins = load(args[0])
    # Summary: per KDE row, the data/condition/rejector cells in which it misses a target.
    kde_rows = sorted({e for rows in cells.values() for (e, _) in rows if e.startswith("kde")})
    total = sum(1 for rows in cells.values() for r in (0, 1) if ("svd", r) in rows)
    print("| KDE row | cells missing a target (of %d) | which (bins) |" % total)
    print("|---|---|---|")
    for e in kde_rows:
        missed = []
        for (ds, cond), rows in cells.items():
            for rej in (0, 1):
                if (e, rej) in rows and ("svd", rej) in rows:
                    m = target_misses(cond, rows, e, rej, bins)
                    if m:
                        missed.append("%s %s%s (%s)" % (ds, cond, " rej" if rej else "",
                                                        ",".join(str(b) for b in m)))
        print("| %s | %d | %s |" % (e, len(missed), "; ".join(missed)))
    for (ds, cond), rows in cells.items():
        print("\n#### %s, %s\n" % (ds, cond))
        print("| estimator | rejectors | " + " | ".join(bins.values()) + " | target |")
        print("|---|---|" + "---|" * len(bins) + "---|")
        for (est, rej), per_bin in sorted(rows.items(), key=lambda kv: (kv[0][1], kv[0][0])):
            pct = ["%d" % round(100.0 * per_bin[b][0] / per_bin[b][1]) for b in bins]
            mark = ""
            if est.startswith("kde"):
                m = target_misses(cond, rows, est, rej, bins)
                mark = "met" if not m else "missed in bin " + ",".join(str(b) for b in m)
            print("| %s | %s | %s | %s |" % (est, "yes" if rej else "no", " | ".join(pct), mark))
    if plots:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import os
        os.makedirs(plots, exist_ok=True)
        keys = list(cells.keys())
        for rej in (0, 1):
            fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.4), sharey=True)
            if len(keys) == 1:
                axes = [axes]
            for ax, (ds, cond) in zip(axes, keys):
                rows = cells[(ds, cond)]
                for (est, r), per_bin in sorted(rows.items()):
                    if r != rej:
                        continue
                    x = [45.0 * (b + 0.5) / len(bins) for b in bins]
                    y = [100.0 * per_bin[b][0] / per_bin[b][1] for b in bins]
                    ax.plot(x, y, marker="o", label=est, linestyle="--" if est == "oracle" else "-")
                ax.set_title("%s\n%s" % (ds, cond), fontsize=9)
                ax.set_xlabel("offset: rotation deg\n(translation = rot/450 of diagonal)", fontsize=7)
                ax.set_ylim(-5, 105)
                ax.grid(alpha=0.3)
            axes[0].set_ylabel("ICP success %")
            axes[-1].legend(fontsize=7, loc="lower left")
            fig.suptitle("ICP %s PCL's rejectors" % ("with" if rej else "without"), fontsize=10)
            fig.tight_layout()
            out = os.path.join(plots, "icp_basin_%s.png" % ("rejectors" if rej else "plain"))
            fig.savefig(out, dpi=90)
            print("\nwrote %s" % out, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
