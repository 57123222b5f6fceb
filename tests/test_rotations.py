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


def test_angle_between_keeps_its_digits_near_zero_and_near_a_half_turn():
    a = Rotation.from_euler("zyx", [40, -20, 75], degrees=True)
    for angle in (1e-7, 1e-4, 0.5, 90.0, 179.9999, 180.0):
        b = a * Rotation.from_rotvec(np.radians(angle) * np.array([0.36, 0.48, 0.8]))
        qa, qb = tuple(wxyz(a)), tuple(wxyz(b))
        # scipy's magnitude is the oracle; at 1e-7° its (and our) error is ~1e-22°, relative 1e-15
        assert q.quat_angle_between_deg(qa, qb) == pytest.approx(angle_deg(qa, qb), rel=1e-9, abs=1e-12)
        assert q.quat_angle_between_deg(qa, tuple(-c for c in qb)) == pytest.approx(angle, rel=1e-9)
    # why not 2·acos|a·b|: near 1 the dot product moves in steps of 1.1e-16, which acos turns into
    # 0° or at least 1.7e-6°, so at 1e-7° it is off by the whole angle or more
    b = a * Rotation.from_rotvec(np.radians(1e-7) * np.array([0.0, 0.0, 1.0]))
    acos_deg = math.degrees(2 * math.acos(min(1.0, abs(float(np.dot(wxyz(a), wxyz(b)))))))
    assert abs(acos_deg - 1e-7) >= 0.99e-7
    assert q.quat_angle_between_deg(tuple(wxyz(a)), tuple(wxyz(b))) == pytest.approx(1e-7, rel=1e-6)


def _arc_checks(a, b, tol=1e-12):
    """shortest_arc(a, b) turns a onto b, about an axis perpendicular to both, by the angle between them."""
    got = rotation(q.shortest_arc(tuple(a), tuple(b)))
    ua, ub = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    np.testing.assert_allclose(got.apply(ua), ub, atol=tol)
    between = math.atan2(np.linalg.norm(np.cross(ua, ub)), float(ua @ ub))
    assert got.magnitude() == pytest.approx(between, abs=tol)
    return got


def test_shortest_arc_is_scipys_minimal_rotation():
    rng = np.random.default_rng(11)
    for a, b in rng.normal(size=(200, 2, 3)) * rng.uniform(0.01, 100.0, size=(200, 2, 1)):
        got = _arc_checks(a, b)
        want, _ = Rotation.align_vectors([b], [a])  # scipy's smallest rotation for one pair of vectors
        assert (got.inv() * want).magnitude() < 1e-9


def test_shortest_arc_for_identical_and_nearly_opposite_vectors():
    rng = np.random.default_rng(12)
    for a in rng.normal(size=(50, 3)):
        assert q.shortest_arc(tuple(a), tuple(3.0 * a)) == pytest.approx(q.IDENTITY, abs=1e-15)
        side = np.cross(a, rng.normal(size=3))
        for eps in (1e-13, 1e-10, 1e-6, 1e-3):  # b a hair off −a: the one arc is still exact
            b = -a / np.linalg.norm(a) * math.cos(eps) + side / np.linalg.norm(side) * math.sin(eps)
            got = _arc_checks(a, b, tol=1e-14)
            axis = got.as_rotvec() / got.magnitude()
            assert abs(axis @ a) < 1e-12 * np.linalg.norm(a)  # perpendicular to a, not tipped by rounding


def test_shortest_arc_for_exactly_opposite_vectors_turns_half_about_the_chosen_axis():
    for a in ((0.0, 0.0, 1.0), (0.0, 0.0, -2.0), (1.0, 0.0, 0.0), (0.3, -0.2, 0.9)):
        b = tuple(-2.0 * c for c in a)
        got = _arc_checks(a, b)  # a half turn by default, about an axis perpendicular to a
        assert got.magnitude() == pytest.approx(math.pi, abs=1e-12)
        chosen = rotation(q.shortest_arc(a, b, opposite_axis=(0.0, 1.0, 0.0) if a[1] == 0 else (1.0, 0.0, 0.0)))
        np.testing.assert_allclose(chosen.apply(a), b / np.linalg.norm(b) * np.linalg.norm(a), atol=1e-12)
        assert chosen.magnitude() == pytest.approx(math.pi, abs=1e-12)
    # +z to −z about x (the accelerometer's flat rotation) and about −y by default (the target pose's)
    np.testing.assert_allclose(rotation(q.shortest_arc((0, 0, 1.0), (0, 0, -1.0), (1.0, 0, 0))).as_matrix(),
                               np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    assert q.shortest_arc((0.0, 0.0, -1.0), (0.0, 0.0, 1.0)) == (0.0, 0.0, -1.0, 0.0)
    # an axis with a part along a keeps only its perpendicular part
    tilted = q.shortest_arc((0.0, 0.0, 1.0), (0.0, 0.0, -1.0), opposite_axis=(1.0, 0.0, 5.0))
    assert tilted == pytest.approx((0.0, 1.0, 0.0, 0.0), abs=1e-15)
    for bad in (((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), ((1.0, 0.0, 0.0), (math.nan, 0.0, 1.0)),
                ((1.0, 0.0, 0.0), (math.inf, 0.0, 0.0))):
        with pytest.raises(ValueError):
            q.shortest_arc(*bad)
    with pytest.raises(ValueError):
        q.shortest_arc((0.0, 0.0, 1.0), (0.0, 0.0, -1.0), opposite_axis=(0.0, 0.0, 3.0))


def test_slerp_is_scipys():
    from scipy.spatial.transform import Slerp

    for k, (ra, rb) in enumerate(zip(RANDOM[:40], RANDOM[40:80])):
        qa, qb = tuple(wxyz(ra)), tuple(wxyz(rb) * (-1.0 if k % 2 else 1.0))  # either sign of q
        oracle = Slerp([0.0, 1.0], Rotation.concatenate([ra, rb]))
        for f in (0.0, 0.25, 0.5, 1.0):
            assert angle_deg(q.slerp(qa, qb, f), wxyz(oracle([f])[0])) < 1e-9
        assert angle_deg(q.slerp(qa, qb, 0.0), qa) < 1e-9 and angle_deg(q.slerp(qa, qb, 1.0), qb) < 1e-9
        # the midpoint is as far from each end, half the way
        mid = q.slerp(qa, qb, 0.5)
        assert angle_deg(qa, mid) == pytest.approx(angle_deg(mid, qb), abs=1e-9)
        assert angle_deg(qa, mid) == pytest.approx(angle_deg(qa, qb) / 2, abs=1e-9)
    assert q.slerp(q.IDENTITY, q.IDENTITY, 0.3) == q.IDENTITY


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
