"""studio.rotations against scipy's Rotation: products, rotation vectors, matrices, normalisation, numpy twins."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studio import rotations as q
from tests.rotation_oracle import angle_deg, rotation, wxyz

RANDOM = Rotation.random(200, random_state=5)


def same_rotation(a, b, tol=1e-12) -> bool:
    """Equal as rotations: q and −q are the same one."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return min(np.abs(a - b).max(), np.abs(a + b).max()) < tol


def test_product_is_scipys_composition():
    for ra, rb in zip(RANDOM[:100], RANDOM[100:]):
        assert same_rotation(q.quat_mul(tuple(wxyz(ra)), tuple(wxyz(rb))), wxyz(ra * rb))
    np.testing.assert_allclose(np.abs(np.sum(q.quat_mul_np(wxyz(RANDOM[:100]), wxyz(RANDOM[100:]))
                                             * wxyz(RANDOM[:100] * RANDOM[100:]), axis=1)), 1.0, atol=1e-12)


def test_conjugate_is_the_inverse():
    for r in RANDOM[:50]:
        assert same_rotation(q.quat_conj(tuple(wxyz(r))), wxyz(r.inv()))


@pytest.mark.parametrize("angle_deg_", [0.0, 1e-9, 0.5, 8.0, 8.2, 13.9, 14.1, 60.0, 179.0])
def test_rotation_vector_is_scipys_in_every_series_branch(angle_deg_):
    # the MacLaurin branches switch at η² = 0.02 (8.1°) and 0.06 (14.0°)
    rng = np.random.default_rng(int(angle_deg_ * 10))
    for _ in range(20):
        axis = rng.normal(size=3)
        v = np.radians(angle_deg_) * axis / np.linalg.norm(axis)
        got = q.quat_from_rotvec(*v)
        want = wxyz(Rotation.from_rotvec(v))
        # the first term each series leaves out bounds its error: η⁵/3840 below 8.1°, η⁷/645120 to 14°
        eta = math.radians(angle_deg_)
        tol = 1e-12 + (eta ** 5 / 3840 if eta * eta <= 0.02 else eta ** 7 / 645120 if eta * eta <= 0.06 else 0.0)
        assert same_rotation(got, want, tol), (got, want)
        assert math.isclose(math.fsum(c * c for c in got), 1.0, abs_tol=1e-15)  # unit by construction
        np.testing.assert_allclose(q.rotvec_from_quat(tuple(want)), v, atol=1e-12)


def test_axis_angle_is_exact_past_180_degrees():
    for deg in (-135.0, 90.0, 200.0, 270.0, 359.0):
        got = q.quat_from_axis_angle((1.0, 1.0, 0.0), deg)
        assert same_rotation(got, wxyz(Rotation.from_rotvec(np.radians(deg) * np.array([1, 1, 0]) / math.sqrt(2))))
    assert q.quat_from_axis_angle((0.0, 0.0, 5.0), 0.0) == q.IDENTITY


def test_matrix_and_rotate_are_scipys():
    for r in RANDOM[:100]:
        m = np.array(q.quat_to_matrix(tuple(wxyz(r))))
        np.testing.assert_allclose(m, r.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(np.array(q.nxp_matrix_from_quat(tuple(wxyz(r)))), r.as_matrix().T, atol=1e-12)
        np.testing.assert_allclose(q.quat_rotate(tuple(wxyz(r)), (0.3, -2.0, 5.0)), r.apply([0.3, -2.0, 5.0]),
                                   atol=1e-12)
    np.testing.assert_allclose(q.nxp_matrix_from_quat_np(wxyz(RANDOM)), np.swapaxes(RANDOM.as_matrix(), 1, 2),
                               atol=1e-12)


def test_matrix_to_quaternion_both_ways_and_near_180_degrees():
    near_half_turns = Rotation.from_rotvec(np.radians(179.999) * Rotation.random(20, random_state=2).apply([1, 0, 0]))
    for r in list(RANDOM[:100]) + list(near_half_turns):
        got = q.quat_from_matrix(r.as_matrix())
        assert got[0] >= 0.0 and same_rotation(got, wxyz(r), 1e-9)
        # NXP's formula takes R = Mᵀ and loses digits near 180°, still within a millidegree
        assert angle_deg(q.quat_from_nxp_matrix(r.as_matrix().T), wxyz(r)) < 1e-3
    for r in RANDOM[:100]:
        assert same_rotation(q.quat_from_nxp_matrix(r.as_matrix().T), wxyz(r), 1e-12)


def test_angle_between_is_scipys_magnitude():
    for ra, rb in zip(RANDOM[:50], RANDOM[50:100]):
        want = math.degrees((ra.inv() * rb).magnitude())
        assert q.quat_angle_between_deg(tuple(wxyz(ra)), tuple(wxyz(rb))) == pytest.approx(want, abs=1e-6)


def test_normalisation_threshold():
    unit = wxyz(RANDOM[0])
    # a scaled quaternion normalises to the same rotation, with w >= 0, down to the corrupt threshold
    for scale in (1e3, 1.0, 0.5, 2e-3, -0.7):
        got = q.quat_normalise(tuple(scale * unit))
        assert got[0] >= 0.0 and same_rotation(got, unit, 1e-12)
    # below 1e-3 (NXP's CORRUPTQUAT), or not finite: the identity, never amplified noise
    assert q.CORRUPT_NORM == 1e-3
    for bad in (9.9e-4 * unit, (0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0), (math.inf, 0.0, 0.0, 0.0),
                (1e-300, 1e-300, 0.0, 0.0)):
        assert q.quat_normalise(tuple(bad)) == q.IDENTITY
    rows = np.array([2 * unit, -unit, 9.9e-4 * unit, [math.nan, 0, 0, 0], [math.inf, 1, 0, 0], [0, 0, 0, 0]])
    out = q.quat_normalise_np(rows)
    assert np.allclose(out[0], unit if unit[0] >= 0 else -unit) and out[1, 0] >= 0
    assert (out[2:] == q.IDENTITY).all()
    for row, got in zip(rows, out):
        np.testing.assert_array_equal(got, q.quat_normalise(tuple(row)))


def test_numpy_versions_equal_the_float_versions():
    rng = np.random.default_rng(9)
    # rotation vectors across all three series branches
    v = rng.normal(size=(300, 3)) * rng.choice([0.01, 0.18, 0.22, 1.5], size=(300, 1))
    qa, qb = wxyz(RANDOM), np.roll(wxyz(RANDOM), 7, axis=0) * 1.3
    want = np.array([q.quat_from_rotvec(*r) for r in v])
    np.testing.assert_allclose(q.quat_from_rotvec_np(v)[:, 1:], want[:, 1:], rtol=0, atol=1e-15)
    # w = √(1 − |xyz|²) turns the last-bit difference of numpy's sum into ~1e-14 where w is small (near 180°)
    np.testing.assert_allclose(q.quat_from_rotvec_np(v)[:, 0], want[:, 0], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(q.quat_mul_np(qa, qb), [q.quat_mul(tuple(a), tuple(b)) for a, b in zip(qa, qb)])
    np.testing.assert_allclose(q.quat_normalise_np(qb), [q.quat_normalise(tuple(b)) for b in qb], rtol=0, atol=1e-15)
    np.testing.assert_allclose(q.nxp_matrix_from_quat_np(qa), [q.nxp_matrix_from_quat(tuple(a)) for a in qa],
                               rtol=0, atol=1e-15)


def test_vector_helpers():
    rng = np.random.default_rng(1)
    for a, b in rng.normal(size=(50, 2, 3)):
        np.testing.assert_allclose(q.cross3(tuple(a), tuple(b)), np.cross(a, b), atol=1e-12)
        assert q.dot3(tuple(a), tuple(b)) == pytest.approx(float(np.dot(a, b)), abs=1e-12)


def test_oracle_conversion_round_trips():
    # the test helper itself: scalar-last scipy ⇄ scalar-first studio, checked on a known rotation
    r = Rotation.from_rotvec([0.0, 0.0, math.pi / 2])  # 90° about z: w = x·0 + cos 45°, z = sin 45°
    np.testing.assert_allclose(wxyz(r), [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)], atol=1e-15)
    assert np.allclose(rotation(wxyz(r)).as_quat(), r.as_quat())
