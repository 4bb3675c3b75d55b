#!/usr/bin/python3
# SPDX-License-Identifier: BSD-3-Clause
"""Open3D's robust point-to-plane ICP on the ICP basin study's problems, as a peer of the study's
rows: per start the same clouds, normals, ground truth, start, max correspondence distance, ICP
budget and convergence test as the PCL rows; rows in icp_basin's CSV schema on stdout.

usage: /usr/bin/python3 bench/icp_basin/open3d_peer.py DIR [--jobs N] [--settings a,b]
           [--spacings FILE] > results.csv

DIR holds what `icp_basin --export DIR` wrote (format in bench/icp_basin/problem_export.h). Needs
Open3D (Debian's python3-open3d 0.16) and numpy.

Settings (row names): `o3d:plain` is TransformationEstimationPointToPlane() without a kernel;
`o3d:KERNEL:k=K` is TransformationEstimationPointToPlane(kernel) with KERNEL one of tukey, huber,
cauchy, gm (TukeyLoss, HuberLoss, CauchyLoss, GMLoss) and the kernel's k = K x the target's median
point spacing (each target point's distance to its nearest other point, median over the target
cloud as exported: with the outliers of the +30 % condition), K in 1, 2, 3, 5. Default: all 17.

The ICP loop runs one Open3D iteration per call (registration_icp with max_iteration=1 from the
previous pose), so that it stops as PCL's IterativeClosestPoint does with the exported settings
(DefaultConvergenceCriteria): after the budget; or when the last increment's rotation has
cos(angle) >= 1 - epsilon and its squared translation <= epsilon (the transformation epsilon);
or when the mean squared correspondence distance of this iteration's correspondences differs by
less than 1e-12 from the previous iteration's. The iteration count is the number of Open3D
iterations run. Open3D has no correspondence rejectors: every row is written once per rejector
setting the export lists, with the same outcomes.

--jobs N: worker processes (default 1); each runs Open3D single-threaded (OMP_NUM_THREADS=1
unless set). The rows do not depend on N.
--spacings FILE: also write (Markdown) per data set and condition the target's median point
spacing (median, min and max over the starts), the unit of the kernels' k.
"""
import glob
import json
import math
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402

KERNELS = (("tukey", "TukeyLoss"), ("huber", "HuberLoss"), ("cauchy", "CauchyLoss"), ("gm", "GMLoss"))
K_FACTORS = (1, 2, 3, 5)
ALL_SETTINGS = ["o3d:plain"] + ["o3d:%s:k=%d" % (name, k) for name, _ in KERNELS for k in K_FACTORS]
MSE_ABSOLUTE = 1e-12  # PCL DefaultConvergenceCriteria's mse_threshold_absolute_
HEADER = ("dataset,condition,rejectors,estimator,bins,bin,start,success,rot_err_deg,"
          "trans_err_pct,iterations")


def parse_setting(name):
    """(kernel class name or None, k factor or None) of a setting name; ValueError if unknown."""
    if name == "o3d:plain":
        return None, None
    parts = name.split(":")
    kernels = dict(KERNELS)
    if len(parts) != 3 or parts[0] != "o3d" or parts[1] not in kernels or not parts[2].startswith("k="):
        raise ValueError("unknown setting %s (o3d:plain or o3d:KERNEL:k=K)" % name)
    return kernels[parts[1]], float(parts[2][2:])


def load_cloud(path):
    a = np.load(path)
    if a.ndim != 2 or a.shape[1] != 6:
        raise ValueError("%s: expected shape (n, 6), got %s" % (path, a.shape))
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(a[:, :3].astype(np.float64))
    pc.normals = o3d.utility.Vector3dVector(a[:, 3:].astype(np.float64))
    return pc


def median_spacing(pc):
    return float(np.median(np.asarray(pc.compute_nearest_neighbor_distance())))


def rotation_angle_deg(a, b):
    """Geodesic angle between the rotations of two 4x4 poses, degrees."""
    r = a[:3, :3] @ b[:3, :3].T
    s = 0.5 * np.linalg.norm([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    c = 0.5 * (np.trace(r) - 1.0)
    return math.degrees(math.atan2(s, c))


def run_icp(source, target, guess, max_dist, budget, epsilon, estimation):
    """(final T_target_source, iterations): Open3D one iteration per call, PCL's stopping rule."""
    reg = o3d.pipelines.registration
    one = reg.ICPConvergenceCriteria(relative_fitness=0.0, relative_rmse=0.0, max_iteration=1)
    pose = guess
    prev_mse = float("inf")
    mse = reg.evaluate_registration(source, target, max_dist, pose).inlier_rmse ** 2
    iterations = 0
    while True:
        result = reg.registration_icp(source, target, max_dist, pose, estimation, one)
        increment = result.transformation @ np.linalg.inv(pose)
        pose = result.transformation
        iterations += 1
        if iterations >= budget:
            break
        cos_angle = 0.5 * (np.trace(increment[:3, :3]) - 1.0)
        if cos_angle >= 1.0 - epsilon and float(increment[:3, 3] @ increment[:3, 3]) <= epsilon:
            break
        if abs(mse - prev_mse) < MSE_ABSOLUTE:
            break
        prev_mse, mse = mse, result.inlier_rmse ** 2
    return pose, iterations


def solve(task):
    """Rows (setting, bin, start, success, rot, trans_pct, iterations) of one problem."""
    directory, cell, problem, settings = task
    reg = o3d.pipelines.registration
    source = load_cloud(os.path.join(directory, problem["source"]))
    target = load_cloud(os.path.join(directory, problem["target"]))
    spacing = median_spacing(target)
    truth = np.array(problem["T_target_source"], dtype=np.float64).reshape(4, 4)
    guess = np.array(problem["guess"], dtype=np.float64).reshape(4, 4)
    icp = cell["icp"]
    out = []
    for name in settings:
        kernel_name, factor = parse_setting(name)
        if kernel_name is None:
            estimation = reg.TransformationEstimationPointToPlane()
        else:
            estimation = reg.TransformationEstimationPointToPlane(
                getattr(reg, kernel_name)(k=factor * spacing))
        pose, iterations = run_icp(source, target, guess, problem["max_correspondence_distance"],
                                   icp["max_iterations"], icp["transformation_epsilon"], estimation)
        rot = rotation_angle_deg(pose, truth)
        trans = float(np.linalg.norm(pose[:3, 3] - truth[:3, 3])) / problem["diagonal"]
        ok = rot < problem["max_rot_deg"] and trans < problem["max_trans"]
        out.append((name, problem["bin"], problem["start"], ok, rot, 100.0 * trans, iterations))
    return spacing, out


def main():
    args = sys.argv[1:]
    jobs = 1
    settings = ALL_SETTINGS
    if "--jobs" in args:
        i = args.index("--jobs")
        jobs = int(args[i + 1])
        del args[i:i + 2]
    if "--settings" in args:
        i = args.index("--settings")
        settings = [s for s in args[i + 1].split(",") if s]
        del args[i:i + 2]
    spacings_file = None
    if "--spacings" in args:
        i = args.index("--spacings")
        spacings_file = args[i + 1]
        del args[i:i + 2]
    if len(args) != 1 or jobs < 1:
        print(__doc__, file=sys.stderr)
        return 2
    for s in settings:
        parse_setting(s)
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    directory = args[0]
    cells = []
    for path in sorted(glob.glob(os.path.join(directory, "*.json"))):
        with open(path) as f:
            cells.append(json.load(f))
    if not cells:
        print("open3d_peer: no problems (*.json) in %s" % directory, file=sys.stderr)
        return 1
    tasks = [(directory, c, p, settings) for c in cells for p in c["problems"]]
    if jobs > 1:
        import multiprocessing
        with multiprocessing.Pool(jobs) as pool:
            results = pool.map(solve, tasks, chunksize=4)
    else:
        results = [solve(t) for t in tasks]

    # icp_basin's row order: cell, rejector setting, row, bin, start.
    print(HEADER)
    table = ["| data set | condition | starts | median | min | max |", "|---|---|---|---|---|---|"]
    k = 0
    for c in cells:
        per = results[k:k + len(c["problems"])]
        k += len(c["problems"])
        spacings = [s for s, _ in per]
        table.append("| %s | %s | %d | %.4g | %.4g | %.4g |" % (
            c["dataset"], c["condition"], len(spacings), float(np.median(spacings)),
            min(spacings), max(spacings)))
        rows = sorted((r for _, rs in per for r in rs),
                      key=lambda r: (settings.index(r[0]), r[1], r[2]))
        for rej in c["icp"]["rejectors"]:
            for name, b, s, ok, rot, trans, its in rows:
                print("%s,%s,%d,%s,%d,%d,%d,%d,%.4g,%.4g,%d" % (
                    c["dataset"], c["condition"], rej, name, c["bins"], b, s, int(ok), rot, trans,
                    its))
    if spacings_file:
        with open(spacings_file, "w") as f:
            f.write("Target median point spacing (nearest-neighbour distance, median over the "
                    "target cloud; over the starts of a data set and condition: median, min, max), "
                    "the unit of the Open3D kernels' k:\n\n" + "\n".join(table) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
