# SPDX-License-Identifier: BSD-3-Clause
"""kdereg.estimate_point_to_plane: point pairs with target normals in, the core's Result out."""
import numpy as np
import pytest

import kdereg
from helpers import rotation_angle_deg, rotation_from_vector, transform


def plane_pairs(seed, n=300, outliers=0.2, noise=1e-3):
    """Pairs source[i] <-> target[i] = T source[i] + noise along normals[i] (random unit vectors,
    so all six degrees of freedom are fixed), T a 3 degree rotation and 5 cm; `outliers` of the
    targets moved 0.3-1 along their normal, a gross error of the signed residual."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    T = transform(rotation_from_vector(axis / np.linalg.norm(axis) * np.radians(3.0)),
                  rng.normal(size=3) * 0.05 / np.sqrt(3))
    source = rng.uniform(-1, 1, (n, 3))
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    target = source @ T[:3, :3].T + T[:3, 3] + normals * rng.normal(0, noise, (n, 1))
    bad = rng.choice(n, int(outliers * n), replace=False)
    target[bad] += normals[bad] * (rng.uniform(0.3, 1.0, (len(bad), 1)) * rng.choice([-1, 1], (len(bad), 1)))
    return source, target, normals, T, bad


def linearised_lls(source, target, normals):
    """One point-to-plane least-squares step from the identity in numpy, as PCL's
    TransformationEstimationPointToPlaneLLS: J_i = [s_i x n_i; n_i], x = -(sum J J^T)^-1 sum J r_i,
    R = R_z(gamma) R_y(beta) R_x(alpha)."""
    J = np.hstack([np.cross(source, normals), normals])
    r = np.einsum("ij,ij->i", source - target, normals)
    a, b, c, *t = np.linalg.solve(J.T @ J, -J.T @ r)
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    Rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return transform(Rz @ Ry @ Rx, t)


def test_recovers_the_transform_where_least_squares_is_pulled_away():
    source, target, normals, T, bad = plane_pairs(1, outliers=0.3)
    r = kdereg.estimate_point_to_plane(source, target, normals)
    lls = linearised_lls(source, target, normals)
    kde_deg, lls_deg = rotation_angle_deg(r.R, T[:3, :3]), rotation_angle_deg(lls[:3, :3], T[:3, :3])
    assert kde_deg < 0.05 and np.linalg.norm(r.t - T[:3, 3]) < 2e-3
    assert lls_deg > 1.0 and lls_deg > 20 * kde_deg
    assert set(np.flatnonzero(r.outlier)) == set(bad)
    assert np.all(r.weights[bad] == 0.0) and r.accepted_count == len(source) - len(bad)
    assert r.residuals.shape == (len(source),) and r.bandwidths.shape[1] == 3
    assert np.all(r.bandwidths[:, 1:] == 0.0)
    # The residuals are the distances along the normals under the result.
    moved = source @ r.R.T + r.t
    assert np.allclose(r.residuals, np.abs(np.einsum("ij,ij->i", moved - target, normals)), atol=1e-12)


def test_least_squares_preset_is_one_linearised_step():
    source, target, normals, _, _ = plane_pairs(2)
    r = kdereg.estimate_point_to_plane(source, target, normals, preset="least-squares")
    assert r.iterations == 0 and r.termination == "least_squares" and not r.outlier.any()
    assert np.allclose(r.T_target_source, linearised_lls(source, target, normals), atol=1e-9)


def test_float32_float64_lists_and_strided_views_give_one_answer():
    source, target, normals, _, _ = plane_pairs(3)
    ref = kdereg.estimate_point_to_plane(source, target, normals).T_target_source
    wide = np.zeros((len(source), 8))                  # rows of 8: normals read at stride 8
    wide[:, :3], wide[:, 4:7] = target, normals
    for args in [(source.tolist(), target.tolist(), normals.tolist()),
                 (source, wide[:, :3], wide[:, 4:7]),
                 (np.asfortranarray(source), target, np.asfortranarray(normals))]:
        assert np.allclose(kdereg.estimate_point_to_plane(*args).T_target_source, ref, atol=1e-12)
    f = kdereg.estimate_point_to_plane(*(a.astype(np.float32) for a in (source, target, normals)))
    assert np.allclose(f.T_target_source, ref, atol=1e-4)
    mixed = kdereg.estimate_point_to_plane(source, target, normals.astype(np.float32))  # copied
    assert np.allclose(mixed.T_target_source, kdereg.estimate_point_to_plane(
        source, target, normals.astype(np.float32).astype(np.float64)).T_target_source, atol=1e-12)


def test_options_prior_and_nonfinite_pairs():
    source, target, normals, _, bad = plane_pairs(4)
    assert kdereg.estimate_point_to_plane(source, target, normals, max_iterations=5).iterations <= 5
    default = kdereg.estimate_point_to_plane(source, target, normals)
    by_object = kdereg.estimate_point_to_plane(source, target, normals, params=kdereg.Params.icp())
    assert np.array_equal(default.T_target_source, by_object.T_target_source)
    prior = np.ones(len(source)); prior[bad] = 0.0
    r = kdereg.estimate_point_to_plane(source, target, normals, preset="least-squares", prior=prior)
    keep = np.setdiff1d(np.arange(len(source)), bad)
    assert np.allclose(r.T_target_source, linearised_lls(source[keep], target[keep], normals[keep]), atol=1e-9)
    normals[7, 2] = np.nan
    r = kdereg.estimate_point_to_plane(source, target, normals)
    assert r.skipped_nonfinite == 1 and np.isnan(r.residuals[7]) and r.weights[7] == 0.0
    with pytest.raises(kdereg.InvalidInput, match="weight_cap"):
        kdereg.estimate_point_to_plane(source, target, normals, weight_cap=3.0)


def test_a_plane_is_degenerate():
    rng = np.random.default_rng(5)
    source = np.c_[rng.uniform(-1, 1, (50, 2)), np.zeros(50)]
    normals = np.tile([0.0, 0.0, 1.0], (50, 1))
    with pytest.raises(kdereg.DegenerateInput):
        kdereg.estimate_point_to_plane(source, source, normals)


N3, N2, N9 = np.zeros((10, 3)), np.zeros((10, 2)), np.zeros((9, 3))


@pytest.mark.parametrize("source, target, normals, message", [
    (N3, N3, N2, r"normals: expected N x 3 rows .* shape \(10, 2\)"),
    (N3, N3, N9, "normals: 9 rows, but target has 10 points"),
    (N3, N3, N9.astype(np.float32), "normals: 9 rows, but target has 10 points"),
    (N3, N3, None, "normals: expected N x 3 rows .* got None"),
    (N3, N9, N9, "target: 9 points, but source has 10"),
    (N2, N3, N3, r"source: expected N x 3 rows .* shape \(10, 2\)"),
    (N3, N3, [["a", "b", "c"]] * 10, "normals: expected an array of numbers"),
    (np.zeros((5, 3)), np.zeros((5, 3)), np.ones((5, 3)), "at least 6"),
])
def test_bad_arrays_raise_a_clear_error(source, target, normals, message):
    with pytest.raises(kdereg.InvalidInput, match=message):
        kdereg.estimate_point_to_plane(source, target, normals)


def test_docstring_names_the_frames():
    doc = kdereg.estimate_point_to_plane.__doc__
    assert "T_target_source" in doc and "normals[i]" in doc and "target frame" in doc
