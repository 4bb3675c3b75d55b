#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Turns icp_basin's per-start CSV (plain or .gz) into Markdown tables (stdout) and, with
--plots DIR, PNG curves.

usage: report.py results.csv[.gz] [--plots docs/figures]

Every estimator sees the same starts, so a KDE row is compared with SVD (and Welsch) start by
start. In one offset bin of a data/condition/rejector cell, b = starts where the reference succeeds
and KDE fails, c = the reverse. KDE is significantly worse when b - c > 1.645 sqrt(b + c)
(McNemar's test, one-sided, 5 %), significantly better when c - b > 1.645 sqrt(b + c).

Targets per KDE row (docs/ICP.md):
  clean, two-scans      never significantly worse than SVD in any bin; median ICP iterations over
                        all starts (a failed start counted at the ICP budget) <= 1.5 x SVD's
                        (pooled over the bins of the cell)
  outliers / overlap    significantly better than SVD in every bin where SVD succeeds < 90 %,
                        never significantly worse than Welsch
A row named `NAME:it=N` ran with an ICP budget of N iterations and is compared with `svd:it=N`
(and `welsch:it=N`) when the run has it. The tables also give, per row, the median final rotation
and translation error over all starts and, where both succeed, beside SVD's.
The `oracle` row (ground-truth outlier mask) is a reference and has no target. Plotting needs
matplotlib (python3-matplotlib); the tables do not.

Point-to-plane (when the run has `lls` or Open3D rows `o3d:...`, from open3d_peer.py): the
pseudo-row `o3d:best` is, per data/condition/rejector cell, the Open3D setting (kernel and k, or
plain) with the most successes over all bins of that cell, chosen in hindsight (it favours the
peer; a tie goes to the setting first in the file); it joins every table. A section "Point-to-plane"
follows the tables above: success per bin of `lls`, `symmetric` and `o3d:best`, the bins where
`lls` succeeds in < 90 % of the starts, every Open3D setting's success per cell, each setting
used for every cell against `o3d:best`, and per cell every row's b/c and verdict against `lls`
and against `o3d:best` (b = starts where the reference succeeds and the row fails). For the KDE
point-to-plane rows (`plane_kde...`, the two-phase `icp_plane_kde...`, and any row `...:reject=kde` with PCL's
CorrespondenceRejectorKDE) a table "Point-to-plane targets" follows: per cell the targets against
`lls` (clean and two-scans: never significantly worse, median errors <= lls's where both succeed,
iterations over all starts <= 1.2 x lls's; errors within ERROR_RESOLUTION count as equal;
outliers and overlap: significantly better where lls
succeeds in < 90 %) and against `o3d:best` (outliers and overlap: never significantly worse).
"""
import csv
import gzip
import math
import statistics
import sys
from collections import OrderedDict, defaultdict

Z = 1.645  # one-sided 5 %


DEFAULT_BUDGET = 50  # icp_basin --icp-iterations default; --budget overrides it
CLEAN_LIKE = ("clean", "twoscans")


def budget_of(est, default):
    """The ICP budget of a row: N for `...:it=N`, else the run's budget."""
    for part in est.split(":")[1:]:
        if part.startswith("it="):
            return int(part[3:])
    return default


def reference(rows, est, name):
    """The reference row (`svd` or `welsch`) at the row's budget, if the run has it."""
    for part in est.split(":")[1:]:
        if part.startswith("it="):
            return rows.get("%s:%s" % (name, part))
    return rows.get(name)


def is_kde_row(est):
    return est.startswith(("kde", "icp_kde"))


def load(path):
    """{(dataset, condition, rejectors): {estimator: {bin: {start: (ok, rot, trans, iters)}}}}"""
    opener = gzip.open if path.endswith(".gz") else open
    cells = OrderedDict()
    nbins = 0
    with opener(path, "rt") as f:
        for r in csv.DictReader(f):
            key = (r["dataset"], r["condition"], int(r["rejectors"]))
            nbins = int(r["bins"])
            per = cells.setdefault(key, OrderedDict()).setdefault(r["estimator"], defaultdict(dict))
            per[int(r["bin"])][int(r["start"])] = (int(r["success"]), float(r["rot_err_deg"]),
                                                    float(r["trans_err_pct"]), int(r["iterations"]))
    return cells, nbins


def bin_label(b, nbins):
    lo, hi = b / nbins, (b + 1) / nbins
    return "%.0f-%.0f° / %.1f-%.1f %%" % (45 * lo, 45 * hi, 10 * lo, 10 * hi)


def mcnemar(ref, est):
    """(b, c, verdict) over the starts both rows ran; verdict 'worse', 'better' or 'tie'."""
    starts = sorted(set(ref) & set(est))
    b = sum(1 for s in starts if ref[s][0] and not est[s][0])
    c = sum(1 for s in starts if est[s][0] and not ref[s][0])
    bound = Z * math.sqrt(b + c)
    verdict = "worse" if b - c > bound else "better" if c - b > bound else "tie"
    return b, c, verdict


def rate(per_bin):
    return sum(v[0] for v in per_bin.values()) / max(1, len(per_bin))


def both_succeed(ref, est):
    """Per start where both succeed: (ref outcome, est outcome), pooled over the bins."""
    pairs = []
    for b in ref:
        if b not in est:
            continue
        for s, r in ref[b].items():
            e = est[b].get(s)
            if e and r[0] and e[0]:
                pairs.append((r, e))
    return pairs


def medians(pairs, side):
    """Medians of rotation error, translation error, iterations of one side (0 ref, 1 est)."""
    if not pairs:
        return None
    return tuple(statistics.median(p[side][k] for p in pairs) for k in (1, 2, 3))


def all_starts_iterations(per, budget):
    """Median ICP iterations over all starts of a row, a failed start counted at the budget."""
    its = [v[3] if v[0] else budget for b in per for v in per[b].values()]
    return statistics.median(its) if its else None


def all_starts_errors(per):
    """Median final rotation and translation error over all starts of a row."""
    vals = [v for b in per for v in per[b].values()]
    if not vals:
        return None
    return statistics.median(v[1] for v in vals), statistics.median(v[2] for v in vals)


def check(key, rows, est, nbins, budget=DEFAULT_BUDGET):
    """(list of missed targets as text, per-bin verdicts vs svd, per-bin verdicts vs welsch)."""
    _, cond, _ = key
    svd, welsch = reference(rows, est, "svd"), reference(rows, est, "welsch")
    vs_svd = {b: mcnemar(svd[b], rows[est][b]) for b in range(nbins)} if svd else {}
    vs_welsch = {b: mcnemar(welsch[b], rows[est][b]) for b in range(nbins)} if welsch else {}
    n = budget_of(est, budget)
    its = (all_starts_iterations(svd, n), all_starts_iterations(rows[est], n)) if svd else None
    missed = missed_targets(cond, ("SVD", svd, vs_svd), ("Welsch", vs_welsch), its, 1.5)
    return missed, vs_svd, vs_welsch


def missed_targets(cond, ref, peer, its, ratio, both=None):
    """The targets a row misses in one cell, as text. `ref` = (name, per-bin outcomes, per-bin
    verdicts against it), `peer` = (name, per-bin verdicts against it), `its` = all-starts iteration
    medians (reference's, row's) or None, `both` = (starts, reference's, row's medians) where both
    succeed, or None. Clean-like cells: never significantly worse than the reference, iterations
    <= ratio x its, with `both` median errors <= its (within ERROR_RESOLUTION); otherwise
    significantly better than the reference where it succeeds < 90 %, never worse than the peer."""
    (name, outcomes, vs_ref), (peer_name, vs_peer) = ref, peer
    missed = []
    if cond in CLEAN_LIKE:
        worse = [b for b, v in vs_ref.items() if v[2] == "worse"]
        if worse:
            missed.append("worse than %s in bin %s" % (name, ",".join(map(str, worse))))
        if both and (both[2][0] > both[1][0] + ERROR_RESOLUTION or
                     both[2][1] > both[1][1] + ERROR_RESOLUTION):
            missed.append("median error above %s's where both succeed" % name)
        if its and its[0] is not None and its[1] is not None and its[1] > ratio * its[0]:
            missed.append("iterations %g vs %g" % (its[1], its[0]))
    else:
        need = [b for b in sorted(vs_ref) if rate(outcomes[b]) < 0.9 and vs_ref[b][2] != "better"]
        if need:
            missed.append("not better than %s in bin %s" % (name, ",".join(map(str, need))))
        worse = [b for b, v in vs_peer.items() if v[2] == "worse"]
        if worse:
            missed.append("worse than %s in bin %s" % (peer_name, ",".join(map(str, worse))))
    return missed


LLS = "lls"
O3D_BEST = "o3d:best"


def is_o3d_setting(est):
    return est.startswith("o3d:") and est != O3D_BEST


def successes(per):
    return sum(v[0] for b in per for v in per[b].values())


def add_o3d_best(cells):
    """Adds the pseudo-row `o3d:best` to every cell with Open3D rows; {cell key: setting chosen}."""
    chosen = {}
    for key, rows in cells.items():
        settings = [e for e in rows if is_o3d_setting(e)]
        if settings:
            best = max(settings, key=lambda e: successes(rows[e]))  # first of the most
            rows[O3D_BEST] = rows[best]
            chosen[key] = best
    return chosen


def per_bin_rates(per, nbins):
    return " / ".join("%d" % round(100 * rate(per[b])) for b in range(nbins))


def point_to_plane_section(cells, nbins, budget, chosen):
    """The point-to-plane tables: the peers per cell, Open3D's settings, verdicts against
    `lls` and `o3d:best`."""
    settings = list(OrderedDict.fromkeys(e for rows in cells.values() for e in rows
                                         if is_o3d_setting(e)))
    print("\n## Point-to-plane\n")
    print("`o3d:best`: per cell the Open3D setting with the most successes over the cell's bins, "
          "chosen in hindsight. Success %% per offset bin (%s).\n" %
          ", ".join(bin_label(b, nbins) for b in range(nbins)))
    print("### The peers per cell\n")
    print("| cell | lls | symmetric | o3d:plain | o3d:best | best setting | bins where lls < 90 % |")
    print("|---|---|---|---|---|---|---|")
    for key, rows in cells.items():
        line = [cell_name(key)]
        for e in (LLS, "symmetric", "o3d:plain", O3D_BEST):
            line.append(per_bin_rates(rows[e], nbins) if e in rows else "")
        line.append(chosen.get(key, ""))
        low = [b for b in range(nbins) if LLS in rows and rate(rows[LLS][b]) < 0.9]
        line.append(", ".join(map(str, low)) if LLS in rows else "")
        print("| " + " | ".join(line) + " |")

    if settings:
        print("\n### Open3D's settings per cell\n")
        print("Success % over all starts of the cell (all bins); the cell's best in bold.\n")
        print("| cell | " + " | ".join(e[4:] for e in settings) + " |")
        print("|---|" + "---|" * len(settings))
        for key, rows in cells.items():
            if key not in chosen:
                continue
            line = [cell_name(key)]
            for e in settings:
                if e not in rows:
                    line.append("")
                    continue
                n = sum(len(rows[e][b]) for b in rows[e])
                v = "%d" % round(100 * successes(rows[e]) / max(1, n))
                line.append("**%s**" % v if e == chosen[key] else v)
            print("| " + " | ".join(line) + " |")

        print("\n### One Open3D setting for every cell\n")
        print("Each setting in every cell, start by start against that cell's `o3d:best` and "
              "against `lls`: bins significantly better / tie / significantly worse; the cells "
              "where it is the best; its successes over all starts.\n")
        print("| setting | successes | cells where best | vs o3d:best | vs lls |")
        print("|---|---|---|---|---|")
        for e in settings:
            tally = {O3D_BEST: defaultdict(int), LLS: defaultdict(int)}
            total = best_cells = 0
            for key, rows in cells.items():
                if e not in rows:
                    continue
                total += successes(rows[e])
                best_cells += chosen.get(key) == e
                for ref in tally:
                    if ref in rows:
                        for b in range(nbins):
                            tally[ref][mcnemar(rows[ref][b], rows[e][b])[2]] += 1
            print("| %s | %d | %d | %s | %s |" % (e, total, best_cells, *(
                "%d / %d / %d" % (t["better"], t["tie"], t["worse"]) for t in tally.values())))

    names = list(OrderedDict.fromkeys(e for rows in cells.values() for e in rows))
    print("\n### Every row against lls and o3d:best\n")
    print("All cells and bins: significantly better / tie / significantly worse.\n")
    print("| row | vs lls | vs o3d:best | vs lls where lls < 90 % |")
    print("|---|---|---|---|")
    for e in names:
        tally = {LLS: defaultdict(int), O3D_BEST: defaultdict(int), "low": defaultdict(int)}
        for rows in cells.values():
            if e not in rows:
                continue
            for ref in (LLS, O3D_BEST):
                if ref in rows:
                    for b in range(nbins):
                        v = mcnemar(rows[ref][b], rows[e][b])[2]
                        tally[ref][v] += 1
                        if ref == LLS and rate(rows[LLS][b]) < 0.9:
                            tally["low"][v] += 1
        print("| %s | %s |" % (e, " | ".join(
            "—" if e == ref or (ref == "low" and e == LLS) else
            "%d / %d / %d" % (t["better"], t["tie"], t["worse"]) for ref, t in tally.items())))

    for key, rows in cells.items():
        print("\n#### %s, point-to-plane\n" % cell_name(key))
        print("Success %% per bin · b/c verdict against `lls`; b/c verdict against `o3d:best` (%s) "
              "per bin; median final rotation error (°) and translation error (%% of the diagonal) "
              "over all starts; median ICP iterations over all starts, a failed start counted at "
              "the budget.\n" % chosen.get(key, "none"))
        head = ["row"] + [bin_label(b, nbins) for b in range(nbins)]
        head += ["vs o3d:best, bin %d" % b for b in range(nbins)]
        head += ["rotation °", "translation %", "iterations, all starts"]
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for est, per in rows.items():
            line = [est]
            for b in range(nbins):
                cell = "%d" % round(100 * rate(per[b]))
                if LLS in rows and est != LLS:
                    v = mcnemar(rows[LLS][b], per[b])
                    cell += " · %d/%d %s" % (v[0], v[1], MARK[v[2]])
                line.append(cell)
            for b in range(nbins):
                if O3D_BEST in rows and est != O3D_BEST:
                    v = mcnemar(rows[O3D_BEST][b], per[b])
                    line.append("%d/%d %s" % (v[0], v[1], MARK[v[2]]))
                else:
                    line.append("")
            errors = all_starts_errors(per)
            line += ["%.3g" % errors[0], "%.3g" % errors[1]] if errors else ["", ""]
            line.append("%g" % all_starts_iterations(per, budget_of(est, budget)))
            print("| " + " | ".join(line) + " |")


# Median final errors (° and % of the diagonal) that differ by less than this are equal: PCL's ICP
# runs in float, and converged poses of two rows differ by round-off of 1e-5 ° and %.
ERROR_RESOLUTION = 1e-3


def is_plane_kde_row(est):
    """A KDE point-to-plane row with targets: the estimator `plane_kde...`, the two-phase
    `icp_plane_kde...` or a row with PCL's CorrespondenceRejectorKDE (`...:reject=kde...`)."""
    return est.startswith(("plane_kde", "icp_plane_kde")) or ":reject=kde" in est


def plane_check(key, rows, est, nbins, budget):
    """(missed targets as text, per-bin verdicts vs lls, per-bin verdicts vs o3d:best, both-succeed
    medians (starts, lls's, the row's) or None, all-starts iteration medians (lls's, the row's))."""
    lls, best = reference(rows, est, LLS), rows.get(O3D_BEST)
    vs_lls = {b: mcnemar(lls[b], rows[est][b]) for b in range(nbins)} if lls else {}
    vs_best = {b: mcnemar(best[b], rows[est][b]) for b in range(nbins)} if best else {}
    both, its = None, None
    if lls:
        pairs = both_succeed(lls, rows[est])
        both = (len(pairs), medians(pairs, 0), medians(pairs, 1)) if pairs else None
        n = budget_of(est, budget)
        its = (all_starts_iterations(lls, n), all_starts_iterations(rows[est], n))
    missed = missed_targets(key[1], (LLS, lls, vs_lls), (O3D_BEST, vs_best), its, 1.2, both)
    return missed, vs_lls, vs_best, both, its


def point_to_plane_targets(cells, nbins, budget):
    """Per KDE point-to-plane row and cell, the targets against `lls` and `o3d:best`."""
    names = list(OrderedDict.fromkeys(e for rows in cells.values() for e in rows
                                      if is_plane_kde_row(e)))
    if not names:
        return
    print("\n### Point-to-plane targets\n")
    print("Clean and two-scans cells: never significantly worse than `lls` in any bin; median final "
          "rotation and translation error <= lls's where both succeed (a difference below %g ° or %% "
          "counts as equal: float round-off); median ICP iterations over "
          "all starts (a failed start counted at the budget) <= 1.2 x lls's. Outlier and overlap "
          "cells: significantly better than `lls` in every bin where lls succeeds in < 90 %% of the "
          "starts; never significantly worse than `o3d:best`. Bins: clean-like bins worse than lls "
          "/ all clean-like bins; bins where lls < 90 %% that the row wins / all such bins; bins worse "
          "than o3d:best / all outlier and overlap bins.\n" % ERROR_RESOLUTION)
    print("| row | cells meeting every target | clean-like: bins worse than lls | lls < 90 %: bins "
          "better than lls | outliers, overlap: bins worse than o3d:best |")
    print("|---|---|---|---|---|")
    for e in names:
        met = total = worse = clean_bins = low_won = low = vs_best_worse = other_bins = 0
        for key, rows in cells.items():
            if e not in rows or LLS not in rows:
                continue
            missed, vs_lls, vs_best, _, _ = plane_check(key, rows, e, nbins, budget)
            total += 1
            met += not missed
            if key[1] in CLEAN_LIKE:
                clean_bins += nbins
                worse += sum(v[2] == "worse" for v in vs_lls.values())
            else:
                other_bins += nbins
                vs_best_worse += sum(v[2] == "worse" for v in vs_best.values())
                for b in range(nbins):
                    if rate(rows[LLS][b]) < 0.9:
                        low += 1
                        low_won += vs_lls[b][2] == "better"
        print("| %s | %d of %d | %d / %d | %d / %d | %d / %d |" % (
            e, met, total, worse, clean_bins, low_won, low, vs_best_worse, other_bins))
    for e in names:
        print("\n#### Targets: %s\n" % e)
        print("Per bin b/c verdict against `lls` (* where lls succeeds in < 90 %) and against "
              "`o3d:best`; where both succeed (all bins): starts, median rotation error (°) and "
              "translation error (% of the diagonal), lls / row; median ICP iterations over all "
              "starts, lls / row.\n")
        print("| cell | vs lls | vs o3d:best | both succeed | rotation ° | translation % | "
              "iterations, all starts | targets |")
        print("|---|---|---|---|---|---|---|---|")
        for key, rows in cells.items():
            if e not in rows or LLS not in rows:
                continue
            missed, vs_lls, vs_best, both, its = plane_check(key, rows, e, nbins, budget)
            per = lambda vs, low: ", ".join("%d/%d %s%s" % (
                v[0], v[1], MARK[v[2]], "*" if low and rate(rows[LLS][b]) < 0.9 else "")
                for b, v in sorted(vs.items()))
            line = [cell_name(key), per(vs_lls, key[1] not in CLEAN_LIKE), per(vs_best, False)]
            if both:
                line += ["%d" % both[0], "%.3g / %.3g" % (both[1][0], both[2][0]),
                         "%.3g / %.3g" % (both[1][1], both[2][1])]
            else:
                line += ["0", "", ""]
            line.append("%g / %g" % its if its else "")
            line.append("met" if not missed else "; ".join(missed))
            print("| " + " | ".join(line) + " |")


def cell_name(key):
    ds, cond, rej = key
    return "%s %s%s" % (ds, cond, ", rejectors" if rej else "")


MARK = {"worse": "**worse**", "better": "better", "tie": "tie"}


def main():
    args = sys.argv[1:]
    if not args:
        print(__doc__, file=sys.stderr)
        return 2
    plots = None
    budget = DEFAULT_BUDGET
    if "--plots" in args:
        i = args.index("--plots")
        plots = args[i + 1]
        del args[i:i + 2]
    if "--budget" in args:
        i = args.index("--budget")
        budget = int(args[i + 1])
        del args[i:i + 2]
    cells, nbins = load(args[0])
    chosen = add_o3d_best(cells)
    kde_rows = sorted({e for rows in cells.values() for e in rows if is_kde_row(e)})
    n_starts = max(len(v) for rows in cells.values() for per in rows.values() for v in per.values())

    print("%d starts per offset bin; b = starts where the reference succeeds and the KDE row "
          "fails, c = the reverse; verdict by McNemar's one-sided test at 5 %% "
          "(|b − c| > 1.645 √(b + c)).\n" % n_starts)
    print("| KDE row | cells missing a target (of %d) | which |" % len(cells))
    print("|---|---|---|")
    for e in kde_rows:
        missed = []
        for key, rows in cells.items():
            if e in rows:
                m, _, _ = check(key, rows, e, nbins, budget)
                if m:
                    missed.append("%s (%s)" % (cell_name(key), "; ".join(m)))
        print("| %s | %d | %s |" % (e, len(missed), "; ".join(missed)))

    print("\nCounts of significant differences, all cells and bins (better / tie / worse):\n")
    print("| KDE row | vs SVD | vs Welsch |")
    print("|---|---|---|")
    for e in kde_rows:
        tally = {"svd": defaultdict(int), "welsch": defaultdict(int)}
        for key, rows in cells.items():
            if e not in rows:
                continue
            _, vs_svd, vs_welsch = check(key, rows, e, nbins, budget)
            for v in vs_svd.values():
                tally["svd"][v[2]] += 1
            for v in vs_welsch.values():
                tally["welsch"][v[2]] += 1
        print("| %s | %s | %s |" % (e, *("%d / %d / %d" % (t["better"], t["tie"], t["worse"])
                                         for t in (tally["svd"], tally["welsch"]))))

    others = [e for e in kde_rows if e != "kde" and budget_of(e, budget) == budget]
    if others and any("kde" in rows for rows in cells.values()):
        print("\nOther KDE rows against the plugin's default `kde`, start by start (b = starts where "
              "`kde` succeeds and the row fails, c = the reverse; bins where the row is significantly "
              "better / ties / is significantly worse; the sums of b and c over all bins):\n")
        print("| KDE row | clean, two scans: better / tie / worse | outliers, overlap: better / tie / worse "
              "| Σb | Σc |")
        print("|---|---|---|---|---|")
        for e in others:
            tally = {True: defaultdict(int), False: defaultdict(int)}
            sb = sc = 0
            for key, rows in cells.items():
                if e not in rows or "kde" not in rows:
                    continue
                for b in range(nbins):
                    v = mcnemar(rows["kde"][b], rows[e][b])
                    tally[key[1] in CLEAN_LIKE][v[2]] += 1
                    sb += v[0]
                    sc += v[1]
            print("| %s | %s | %s | %d | %d |" % (e, *("%d / %d / %d" % (t["better"], t["tie"], t["worse"])
                                                    for t in (tally[True], tally[False])), sb, sc))

    for key, rows in cells.items():
        ds, cond, rej = key
        print("\n#### %s\n" % cell_name(key))
        clean_like = cond in CLEAN_LIKE
        print("Success % per bin; for KDE rows `b/c verdict` against SVD" +
              ("" if clean_like else " and against Welsch") + "; median final rotation error (°) "
              "and translation error (% of the diagonal) over all starts; median ICP iterations "
              "over all starts, a failed start counted at the budget.\n")
        head = ["estimator"] + [bin_label(b, nbins) for b in range(nbins)]
        if not clean_like:
            head += ["vs Welsch, bin %d" % b for b in range(nbins)]
        head += ["rotation °", "translation %", "iterations, all starts", "target"]
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for est, per in rows.items():
            line = [est]
            errors = all_starts_errors(per)
            tail = ["%.3g" % errors[0], "%.3g" % errors[1]] if errors else ["", ""]
            tail.append("%g" % all_starts_iterations(per, budget_of(est, budget)))
            if is_kde_row(est):
                missed, vs_svd, vs_welsch = check(key, rows, est, nbins, budget)
                for b in range(nbins):
                    s = "%d" % round(100 * rate(per[b]))
                    if b in vs_svd:
                        v = vs_svd[b]
                        s += " · %d/%d %s" % (v[0], v[1], MARK[v[2]])
                    line.append(s)
                if not clean_like:
                    for b in range(nbins):
                        v = vs_welsch.get(b)
                        line.append("%d/%d %s" % (v[0], v[1], MARK[v[2]]) if v else "")
                line += tail
                line.append("met" if not missed else "; ".join(missed))
            else:
                line += ["%d" % round(100 * rate(per[b])) for b in range(nbins)]
                if not clean_like:
                    line += [""] * nbins
                line += tail
                line.append("")
            print("| " + " | ".join(line) + " |")
        if clean_like and "svd" in rows:
            print("\nWhere both succeed (all bins): median final rotation error (°), translation "
                  "error (% of the diagonal), ICP iterations, SVD vs the row.\n")
            print("| estimator | starts | rotation ° (SVD / row) | translation % (SVD / row) | "
                  "iterations (SVD / row) |")
            print("|---|---|---|---|---|")
            for est in rows:
                ref = reference(rows, est, "svd")
                if est.startswith("svd") or ref is None:
                    continue
                pairs = both_succeed(ref, rows[est])
                ms, me = medians(pairs, 0), medians(pairs, 1)
                if not ms:
                    print("| %s | 0 | | | |" % est)
                    continue
                print("| %s | %d | %.3g / %.3g | %.3g / %.3g | %g / %g |" % (
                    est, len(pairs), ms[0], me[0], ms[1], me[1], ms[2], me[2]))

    if any(LLS in rows or chosen.get(key) for key, rows in cells.items()):
        point_to_plane_section(cells, nbins, budget, chosen)
        point_to_plane_targets(cells, nbins, budget)

    if plots:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import os
        os.makedirs(plots, exist_ok=True)
        datasets = list(OrderedDict.fromkeys(k[0] for k in cells))
        conditions = list(OrderedDict.fromkeys(k[1] for k in cells))
        for rej in (0, 1):
            fig, axes = plt.subplots(len(conditions), len(datasets), squeeze=False,
                                     figsize=(2.6 * len(datasets), 2.5 * len(conditions)), sharey=True)
            for i, cond in enumerate(conditions):
                for j, ds in enumerate(datasets):
                    ax = axes[i][j]
                    key = (ds, cond, rej)
                    if key not in cells:
                        ax.axis("off")
                        continue
                    for est, per in cells[key].items():
                        x = [45.0 * (b + 0.5) / nbins for b in range(nbins)]
                        y = [100.0 * rate(per[b]) for b in range(nbins)]
                        ax.plot(x, y, marker="o", label=est, linestyle="--" if est == "oracle" else "-")
                    ax.set_title("%s, %s" % (ds, cond), fontsize=8)
                    ax.set_ylim(-5, 105)
                    ax.grid(alpha=0.3)
                    if i == len(conditions) - 1:
                        ax.set_xlabel("rotation offset, deg", fontsize=7)
                axes[i][0].set_ylabel("ICP success %", fontsize=7)
            axes[0][0].legend(fontsize=6, loc="lower left")
            fig.suptitle("ICP %s PCL's rejectors" % ("with" if rej else "without"), fontsize=10)
            fig.tight_layout()
            out = os.path.join(plots, "icp_basin_%s.png" % ("rejectors" if rej else "plain"))
            fig.savefig(out, dpi=90)
            print("\nwrote %s" % out, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
