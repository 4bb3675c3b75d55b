#!/usr/bin/python3
# SPDX-License-Identifier: BSD-3-Clause
"""Pose mode with markers (robot poses + camera-measured markers, offsets unknown) against the
point-pair default on the same observations, with gross errors.

Each set is kdereg_simulate --markers (eye-to-hand, 55 poses, 2 markers on the tool: 110
observations, the point-pair set's camera noise 0.2 / 0.2 / 0.6 mm and its gross errors of 20 mm
in a random direction on 0, 10, 20, 30 % of the observations). Methods, all by the built
kdereg_handeye:
  pose kde   --poses/--markers, --method kde (the default: the pipeline of estimate())
  pose lse   --poses/--markers, --method lse
  pairs kde  the same observations paired with the markers' true base-frame positions (pairs.txt,
             the offsets known): point-pair mode, the default estimate()
  pairs lse  the same, least squares
  pose oracle, pairs oracle  least squares on the observations without a gross error (the
             efficient estimator for the clean part: what each mode could reach at best)
Error of X = T_base_camera against the truth: geodesic angle (deg) and translation distance (mm);
the table gives the median and the 90th percentile over the seeds.

Usage (from the repository root, after building kdereg_handeye and kdereg_simulate):
  /usr/bin/python3 bench/handeye_markers/study.py [--build build] [--seeds 50] [--out FILE.md]
      [--handeye PATH (another kdereg_handeye to run, e.g. of an older build)]
      [--fractions 0,0.1,0.2,0.3]
"""
import argparse
import os
import subprocess
import tempfile

import numpy as np

FRACTIONS = [0.0, 0.1, 0.2, 0.3]
METHODS = ["pose kde", "pose lse", "pose oracle", "pairs kde", "pairs lse", "pairs oracle"]


def read_matrix(text):
    rows = [[float(v) for v in line.split()] for line in text.splitlines()
            if line.strip() and not line.startswith("#")]
    return np.array(rows[:4])


def errors(x, truth):
    r = x[:3, :3] @ truth[:3, :3].T
    angle = np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))
    return angle, np.linalg.norm(x[:3, 3] - truth[:3, 3])


def run(cmd):
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default="build")
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--out", default="")
    ap.add_argument("--handeye", default="", help="another kdereg_handeye (e.g. an older build)")
    ap.add_argument("--fractions", default=",".join(str(f) for f in FRACTIONS),
                    help="comma-separated gross-error fractions")
    a = ap.parse_args()
    fractions = [float(f) for f in a.fractions.split(",")]
    sim = os.path.join(a.build, "apps", "kdereg_simulate")
    he = a.handeye or os.path.join(a.build, "apps", "kdereg_handeye")
    res = {(f, m): [] for f in fractions for m in METHODS}
    with tempfile.TemporaryDirectory() as tmp:
        for f in fractions:
            for seed in range(1, a.seeds + 1):
                d = os.path.join(tmp, f"s{seed}")
                truth = read_matrix(run([sim, "--markers", "--out-dir", d, "--seed", str(seed),
                                         "--poses", "55", "--outlier-fraction", str(f)]))
                bad = {int(l) for l in open(f"{d}/outliers.txt") if not l.startswith("#")}
                for name in ("markers", "pairs"):
                    rows = [l for l in open(f"{d}/{name}.txt") if not l.startswith("#")]
                    with open(f"{d}/{name}_clean.txt", "w") as fh:
                        fh.writelines(r for k, r in enumerate(rows) if k not in bad)

                def pose(markers):
                    return [he, "--poses", f"{d}/poses.txt", "--markers", f"{d}/{markers}",
                            "--mounting", "eye-to-hand", "--pose-format", "matrix"]
                for m, cmd in (("pose kde", pose("markers.txt") + ["--method", "kde"]),
                               ("pose lse", pose("markers.txt") + ["--method", "lse"]),
                               ("pose oracle", pose("markers_clean.txt") + ["--method", "lse"]),
                               ("pairs kde", [he, f"{d}/pairs.txt", "--method", "kde"]),
                               ("pairs lse", [he, f"{d}/pairs.txt", "--method", "lse"]),
                               ("pairs oracle", [he, f"{d}/pairs_clean.txt", "--method", "lse"])):
                    res[(f, m)].append(errors(read_matrix(run(cmd)), truth))
    lines = ["| gross errors | method | rotation median / p90 (deg) | translation median / p90 (mm) |",
             "|---|---|---|---|"]
    for f in fractions:
        for m in METHODS:
            e = np.array(res[(f, m)])
            lines.append(f"| {int(round(100 * f))} % | {m} | {np.median(e[:, 0]):.4f} / "
                         f"{np.percentile(e[:, 0], 90):.4f} | {np.median(e[:, 1]):.3f} / "
                         f"{np.percentile(e[:, 1], 90):.3f} |")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if a.out:
        with open(a.out, "w") as fh:
            fh.write(f"<!-- bench/handeye_markers/study.py --seeds {a.seeds} -->\n" + text)


if __name__ == "__main__":
    main()
