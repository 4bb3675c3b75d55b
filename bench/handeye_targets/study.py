#!/usr/bin/python3
# SPDX-License-Identifier: BSD-3-Clause
"""Hand-eye from calibration-target poses: kdereg_handeye --target-poses against OpenCV 4.6.

Held-out error by K-fold cross-validation over whole poses: every method is calibrated on the
training folds (the same folds for all), then each held-out pose's T_camera_target is predicted,
T = X^-1 A^-1 Y, and compared with the measured one (geodesic angle in degrees, translation
distance in mm; on Tabb's data also the reprojection of the board's corners in pixels).

Methods: kdereg kde (the default) and lse (least squares of the same model), run as the built
kdereg_handeye on files of the training folds; OpenCV calibrateHandEye (TSAI, PARK, HORAUD,
ANDREFF, DANIILIDIS: X only, Y then averaged over the training poses, Y_k = A_k X C_k, rotation by
the chordal mean) and calibrateRobotWorldHandEye (SHAH, LI: X and Y). On Tabb's data also
"kde S=147": kde with --rotation-scale 147.2, the size of Tabb's board (TABB_VARIANTS).

Data: Tabb's dataset 1 (data/handeye/tabb2017_rwhe_dataset1, 88 eye-in-hand poses) and simulated
sets of kdereg_simulate --target-poses with 0, 10, 20, 30 % faulty poses (board flip, robot pose of
the next image, 2-5 deg bad PnP rotation); on those the held-out error counts the clean poses only,
and kde's flags on the whole set give the flag rates.

OpenCV is a peer for this benchmark only (apt-get install python3-opencv); kdereg does not use it.

Usage (from the repository root, after building kdereg_handeye and kdereg_simulate):
  /usr/bin/python3 bench/handeye_targets/study.py [--build build] [--folds 10] [--seeds 10]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import cv2
import numpy as np

HAND_EYE = [("TSAI", cv2.CALIB_HAND_EYE_TSAI), ("PARK", cv2.CALIB_HAND_EYE_PARK),
            ("HORAUD", cv2.CALIB_HAND_EYE_HORAUD), ("ANDREFF", cv2.CALIB_HAND_EYE_ANDREFF),
            ("DANIILIDIS", cv2.CALIB_HAND_EYE_DANIILIDIS)]
ROBOT_WORLD = [("SHAH", cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH), ("LI", cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI)]
METHODS = ["kde", "lse"] + [n for n, _ in HAND_EYE] + [n for n, _ in ROBOT_WORLD]
# kde with the rotation scale set to the size of Tabb's board: S = 147.2 mm/rad, the RMS distance
# of its 48 corners from the board's origin, so that s·|δθ| is the RMS displacement of the board's
# own points that the rotation error causes (the default S is the camera distance, 1863 mm).
TABB_VARIANTS = {"kde S=147": ["--rotation-scale", "147.2"]}

# Tabb's camera (cali.txt) and board (README_input_format: 28.5 mm squares, 8 x 6): the corners of
# an 8 x 6 grid at 28.5 mm in the target's plane, projected with the pinhole model (both the
# predicted and the measured pose are projected the same way, so distortion is left out).
TABB_K = np.array([[1081.59, 0.0, 317.249], [0.0, 1083.49, 245.791], [0.0, 0.0, 1.0]])
TABB_CORNERS = np.array([[28.5 * i, 28.5 * j, 0.0] for j in range(6) for i in range(8)])


def inv(t):
    r = np.eye(4)
    r[:3, :3] = t[:3, :3].T
    r[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return r


def compose(r, t):
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = np.ravel(t)
    return m


def angle_deg(a, b):
    rv, _ = cv2.Rodrigues(a[:3, :3] @ b[:3, :3].T)
    return float(np.degrees(np.linalg.norm(rv)))


def read_matrices(path, invert=False):
    rows = [l.split() for l in open(path) if l.strip() and not l.startswith("#")]
    out = []
    for r in rows:
        v = [float(x) for x in r]
        if len(v) == 16:
            m = np.array(v).reshape(4, 4)
        else:  # x y z rx ry rz
            rmat, _ = cv2.Rodrigues(np.array(v[3:6]))
            m = compose(rmat, v[:3])
        out.append(inv(m) if invert else m)
    return out


def write_matrices(path, mats):
    with open(path, "w") as f:
        for m in mats:
            f.write(" ".join("%.17g" % x for x in m.ravel()) + "\n")


def robot_term(robot, mounting):
    """A_k of A X = Y B: T_base_tool (eye-in-hand) or T_tool_base (eye-to-hand)."""
    return robot if mounting == "eye-in-hand" else inv(robot)


def predict(x, y, robot, mounting):
    return inv(x) @ inv(robot_term(robot, mounting)) @ y


def chordal_mean(mats):
    u, _, vt = np.linalg.svd(sum(m[:3, :3] for m in mats))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    return compose(u @ d @ vt, np.mean([m[:3, 3] for m in mats], axis=0))


def opencv_calibrations(robots, targets, mounting):
    a = [robot_term(r, mounting) for r in robots]
    out = {}
    r_t2c = [c[:3, :3] for c in targets]
    t_t2c = [c[:3, 3].reshape(3, 1) for c in targets]
    for name, method in HAND_EYE:
        # calibrateHandEye's gripper2base is A_k: T_base_tool eye-in-hand; for eye-to-hand OpenCV's
        # documentation passes base2gripper (T_tool_base) and gets cam2base back.
        r, t = cv2.calibrateHandEye([m[:3, :3] for m in a], [m[:3, 3].reshape(3, 1) for m in a],
                                    r_t2c, t_t2c, method=method)
        x = compose(r, t)
        out[name] = (x, chordal_mean([ak @ x @ c for ak, c in zip(a, targets)])) \
            if np.all(np.isfinite(x)) else None
    a_inv = [inv(m) for m in a]
    for name, method in ROBOT_WORLD:
        # C_k W = Z G_k with W = base2world = Y^-1, Z = gripper2cam = X^-1, G_k = A_k^-1.
        rw, tw, rz, tz = cv2.calibrateRobotWorldHandEye(
            r_t2c, t_t2c, [m[:3, :3] for m in a_inv], [m[:3, 3].reshape(3, 1) for m in a_inv],
            method=method)
        x, y = inv(compose(rz, tz)), inv(compose(rw, tw))
        out[name] = (x, y) if np.all(np.isfinite(x)) and np.all(np.isfinite(y)) else None
    return out


def kdereg_calibrations(exe, robots, targets, mounting, tmp, variants=None):
    """kde, lse and each of `variants` (name -> extra options of --method kde)."""
    write_matrices(os.path.join(tmp, "robots.txt"), robots)
    write_matrices(os.path.join(tmp, "targets.txt"), targets)
    out = {}
    runs = [("kde", ["--method", "kde"]), ("lse", ["--method", "lse"])]
    runs += [(name, ["--method", "kde"] + extra) for name, extra in (variants or {}).items()]
    for method, options in runs:
        report = os.path.join(tmp, "report.json")
        subprocess.run([exe, "--poses", os.path.join(tmp, "robots.txt"), "--target-poses",
                        os.path.join(tmp, "targets.txt"), "--pose-format", "matrix", "--mounting",
                        mounting, "-o", report] + options,
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        j = json.load(open(report))
        out[method] = (np.array(j["transform"]), np.array(j["target_pose"]),
                       [s["outlier"] for s in j["samples"]])
    return out


def reprojection_px(pred, meas):
    def project(t):
        p = (t[:3, :3] @ TABB_CORNERS.T).T + t[:3, 3]
        uv = (TABB_K @ p.T).T
        return uv[:, :2] / uv[:, 2:3]
    return float(np.mean(np.linalg.norm(project(pred) - project(meas), axis=1)))


FAILED = {}  # method -> folds whose calibration was not finite (their poses are left out)


def cross_validate(exe, robots, targets, mounting, folds, seed, tmp, pixels=False, variants=None):
    """Per method, per held-out pose: (rotation deg, translation mm, pixels or nan)."""
    n = len(robots)
    order = np.random.default_rng(seed).permutation(n)
    errors = {m: np.full((n, 3), np.nan) for m in METHODS + list(variants or {})}
    for f in range(folds):
        test = order[f::folds]
        train = np.setdiff1d(order, test)
        tr_r = [robots[i] for i in train]
        tr_c = [targets[i] for i in train]
        cal = {k: v[:2] for k, v in
               kdereg_calibrations(exe, tr_r, tr_c, mounting, tmp, variants).items()}
        cal.update(opencv_calibrations(tr_r, tr_c, mounting))
        for m, xy in cal.items():
            if xy is None:
                FAILED[m] = FAILED.get(m, 0) + 1
                continue
            x, y = xy
            for i in test:
                p = predict(x, y, robots[i], mounting)
                errors[m][i] = (angle_deg(p, targets[i]), np.linalg.norm(p[:3, 3] - targets[i][:3, 3]),
                                reprojection_px(p, targets[i]) if pixels else np.nan)
    return errors


def table(rows, header):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--folds", type=int, default=10)
    ap.add_argument("--seeds", type=int, default=10, help="simulated sets per fault fraction")
    ap.add_argument("--poses", type=int, default=40, help="poses per simulated set")
    ap.add_argument("--json", default="", help="also write the numbers here")
    args = ap.parse_args()
    exe = os.path.join(args.build, "apps", "kdereg_handeye")
    sim = os.path.join(args.build, "apps", "kdereg_simulate")
    results = {"opencv": cv2.__version__, "folds": args.folds}
    print("OpenCV %s, %d-fold cross-validation over whole poses\n" % (cv2.__version__, args.folds))
    with tempfile.TemporaryDirectory() as tmp:
        # ------------------------------------------------------------ Tabb's dataset 1
        d = "data/handeye/tabb2017_rwhe_dataset1"
        robots = read_matrices(os.path.join(d, "ROBOT_POSES.txt"), invert=True)
        targets = read_matrices(os.path.join(d, "TARGET_POSES.txt"))
        # Every method on all 88 poses against Tabb's result (OpenCV's regression thresholds are
        # 1 deg and 50 mm): X = T_tool_camera = Z^-1, Y = T_base_target = X_Tabb^-1.
        tokens = open(os.path.join(d, "rwhe_AA_RPI", "transformations.txt")).read().split()
        i = tokens.index("X")
        y_ref = inv(np.array([float(v) for v in tokens[i + 1:i + 17]]).reshape(4, 4))
        i = tokens.index("Z")
        x_ref = inv(np.array([float(v) for v in tokens[i + 2:i + 18]]).reshape(4, 4))
        full = {k: v[:2] for k, v in
                kdereg_calibrations(exe, robots, targets, "eye-in-hand", tmp, TABB_VARIANTS).items()}
        full.update(opencv_calibrations(robots, targets, "eye-in-hand"))
        rows = []
        results["tabb_reference"] = {}
        for m in METHODS + list(TABB_VARIANTS):
            x, y = full[m]
            dev = [angle_deg(x, x_ref), np.linalg.norm(x[:3, 3] - x_ref[:3, 3]),
                   angle_deg(y, y_ref), np.linalg.norm(y[:3, 3] - y_ref[:3, 3])]
            results["tabb_reference"][m] = dev
            rows.append([m] + ["%.3f" % v for v in dev])
        print("Tabb dataset 1, all 88 poses: X and Y against Tabb's result (deg, mm)")
        print(table(rows, ["method", "X rot.", "X transl.", "Y rot.", "Y transl."]) + "\n")
        e = cross_validate(exe, robots, targets, "eye-in-hand", args.folds, 1, tmp, pixels=True,
                           variants=TABB_VARIANTS)
        rows = []
        results["tabb"] = {}
        for m in METHODS + list(TABB_VARIANTS):
            mean = np.nanmean(e[m], axis=0)
            med = np.nanmedian(e[m], axis=0)
            results["tabb"][m] = {"rotation_deg": mean[0], "translation_mm": mean[1], "pixels": mean[2],
                                  "median_rotation_deg": med[0], "median_translation_mm": med[1],
                                  "median_pixels": med[2]}
            rows.append([m, "%.4f" % mean[0], "%.3f" % mean[1], "%.3f" % mean[2],
                         "%.4f" % med[0], "%.3f" % med[1], "%.3f" % med[2]])
        print("Tabb dataset 1 (88 eye-in-hand poses), held-out T_camera_target, mean and median over poses")
        print(table(rows, ["method", "rot. mean (deg)", "transl. mean (mm)", "reproj. mean (px)",
                           "rot. median", "transl. median", "reproj. median"]))
        # ------------------------------------------------------------ simulated faults
        results["simulated"] = {}
        for mounting in ("eye-in-hand", "eye-to-hand"):
            rows = []
            clean_ref = None
            for fraction in (0.0, 0.1, 0.2, 0.3):
                acc = {m: [] for m in METHODS}
                flag_bad = flag_clean = n_bad = n_clean = 0
                for seed in range(1, args.seeds + 1):
                    out = os.path.join(tmp, "sim")
                    subprocess.run([sim, "--target-poses", "--out-dir", out, "--mounting", mounting,
                                    "--poses", str(args.poses), "--fault-fraction", str(fraction),
                                    "--seed", str(seed)], check=True, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
                    robots = read_matrices(os.path.join(out, "poses.txt"))
                    targets = read_matrices(os.path.join(out, "targets.txt"))
                    faulty = {int(l.split()[0]) for l in open(os.path.join(out, "faults.txt"))
                              if l.strip() and not l.startswith("#")}
                    clean = np.array([i not in faulty for i in range(len(robots))])
                    e = cross_validate(exe, robots, targets, mounting, args.folds, seed, tmp)
                    for m in METHODS:
                        acc[m].append(e[m][clean, :2])
                    flags = kdereg_calibrations(exe, robots, targets, mounting, tmp)["kde"][2]
                    flag_bad += sum(f for f, c in zip(flags, clean) if not c)
                    flag_clean += sum(f for f, c in zip(flags, clean) if c)
                    n_bad += int((~clean).sum())
                    n_clean += int(clean.sum())
                means = {m: np.nanmean(np.vstack(acc[m]), axis=0) for m in METHODS}
                if fraction == 0.0:
                    clean_ref = means["kde"]
                key = "%s %d%%" % (mounting, round(100 * fraction))
                results["simulated"][key] = {
                    "methods": {m: {"rotation_deg": v[0], "translation_mm": v[1]} for m, v in means.items()},
                    "kde_vs_clean": list(means["kde"] / clean_ref),
                    "flagged_faulty": flag_bad / n_bad if n_bad else None,
                    "flagged_clean": flag_clean / n_clean}
                best = min((m for m in METHODS if m not in ("kde", "lse")), key=lambda m: means[m][1])
                rows.append(["%d %%" % round(100 * fraction),
                             "%.4f / %.3f" % tuple(means["kde"]),
                             "%.2f / %.2f" % tuple(means["kde"] / clean_ref),
                             ("%.1f %%" % (100.0 * flag_bad / n_bad)) if n_bad else "-",
                             "%.1f %%" % (100.0 * flag_clean / n_clean),
                             "%.4f / %.3f" % tuple(means["lse"])]
                            + ["%.3f / %.2f" % tuple(means[m]) for m, _ in HAND_EYE + ROBOT_WORLD]
                            + [best])
            print("\nSimulated, %s, %d sets of %d poses per row; held-out error on the clean poses, "
                  "mean rotation (deg) / translation (mm)" % (mounting, args.seeds, args.poses))
            print(table(rows, ["faulty", "kde", "kde / kde clean", "faulty flagged", "clean flagged",
                               "lse"] + [n for n, _ in HAND_EYE + ROBOT_WORLD] + ["best OpenCV (transl.)"]))
    if FAILED:
        print("\nFolds without a finite calibration (their held-out poses left out): " +
              ", ".join("%s %d" % kv for kv in sorted(FAILED.items())))
    results["failed_folds"] = FAILED
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1, default=float)


if __name__ == "__main__":
    sys.exit(main())
