"""Kinematics of the ARAS-Diamond and its data sheet loader, checked by geometry (loop closure,
round trips, finite differences, rotations) rather than by stored numbers."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from plant_fmu.runtime import kinematics as kin
from plant_fmu.runtime.datasheet import (
    DEFAULT_DATASHEET_PATH,
    LINK_NAMES,
    DatasheetError,
    load_datasheet,
    parse_datasheet,
)

SHEET = load_datasheet()
ALPHA, BETA = SHEET.proximal_arc, SHEET.distal_arc
MARGIN = math.radians(2.0)
# The workspace grid: phi all round, gamma between the two singularity margins.
PHIS = np.linspace(-math.pi, math.pi, 9)
GAMMAS = np.linspace(MARGIN, ALPHA + BETA - MARGIN, 11)[1:-1]
GRID = [(float(p), float(g)) for p in PHIS for g in GAMMAS]
# A second, asymmetric geometry (alpha != beta) to keep the formulas general.
OTHER = (math.radians(40.0), math.radians(55.0))


def rotate(vector, axis, angle):
    """Rodrigues' rotation of `vector` about the unit `axis` by `angle`."""
    v, k = np.asarray(vector), np.asarray(axis)
    return v * math.cos(angle) + np.cross(k, v) * math.sin(angle) + k * np.dot(k, v) * (1 - math.cos(angle))


# ------------------------------------------------------------------------------ data sheet

def test_datasheet_converts_degrees_to_radians_and_keeps_si_values():
    with open(DEFAULT_DATASHEET_PATH, "rb") as handle:
        raw = tomllib.load(handle)
    assert SHEET.proximal_arc == pytest.approx(math.radians(raw["geometry"]["proximal_arc_deg"]), rel=1e-15)
    assert SHEET.distal_arc == pytest.approx(math.radians(raw["geometry"]["distal_arc_deg"]), rel=1e-15)
    assert SHEET.operating_point == pytest.approx(
        (math.radians(raw["operating_point"]["phi_deg"]), math.radians(raw["operating_point"]["gamma_deg"])))
    for name in LINK_NAMES:
        link, table = SHEET.link(name), raw["links"][name]
        assert link.mass == table["mass"]
        assert link.com_arc == pytest.approx(math.radians(table["com_arc_deg"]), rel=1e-15)
        assert link.inertia_com == tuple(table["inertia_com"])
    assert [link.name for link in SHEET.links] == list(LINK_NAMES)


def _document():
    with open(DEFAULT_DATASHEET_PATH, "rb") as handle:
        return tomllib.load(handle)


def _set(document, path, value):
    *parents, key = path
    table = document
    for parent in parents:
        table = table[parent]
    if value is _DELETE:
        del table[key]
    else:
        table[key] = value
    return document


_DELETE = object()


@pytest.mark.parametrize("path, value, pattern", [
    (("geometry",), _DELETE, r"missing table \[geometry\]"),
    (("geometry", "proximal_arc_deg"), _DELETE, r"\[geometry\] has no key 'proximal_arc_deg'"),
    (("geometry", "proximal_arc_deg"), 95.0, r"proximal_arc_deg = 95.0; expected a value in \(0, 90\) deg"),
    (("geometry", "distal_arc_deg"), "45", r"distal_arc_deg = '45'; expected a finite number"),
    (("geometry", "gravity"), [0.0, -9.81], r"gravity = \[0.0, -9.81\]; expected a list of 3"),
    (("links", "distal_1", "mass"), -0.1, r"\[links.distal_1\] mass = -0.1; expected a value in \(0, inf\) kg"),
    (("links", "distal_2", "com_distance"), -0.2, r"\[links.distal_2\] com_distance = -0.2"),
    (("links", "proximal_1", "axis"), "b", r"\[links.proximal_1\] axis = 'b'; expected 'a'"),
    (("links", "proximal_2", "toward"), "c", r"\[links.proximal_2\] toward = 'c'; expected 'b'"),
    (("links", "proximal_2", "inertia_com"), [1e-4, 0.0, 1e-5],
     r"\[links.proximal_2\] inertia_com\[1\] = 0.0; expected a positive number"),
    (("links", "distal_1"), _DELETE, r"missing table \[links.distal_1\]"),
    (("links", "tool"), {"mass": 1.0}, r"unknown link\(s\) \['tool'\]"),
    (("operating_point", "gamma_deg"), 95.0, r"gamma_deg = 95.0; expected a value in \(0, 90\) deg"),
    (("check_values", "mass_matrix"), [[1.0, 2.0]], r"mass_matrix = .*; expected a 2x2 list"),
])
def test_bad_datasheet_entries_are_named(path, value, pattern):
    document = _set(_document(), path, value)
    with pytest.raises(DatasheetError, match=pattern):
        parse_datasheet(document, source="sheet.toml")


def test_datasheet_file_errors(tmp_path):
    with pytest.raises(DatasheetError, match="does not exist"):
        load_datasheet(tmp_path / "missing.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[geometry\nproximal_arc_deg = 45\n")
    with pytest.raises(DatasheetError, match="broken.toml.*not valid TOML"):
        load_datasheet(broken)


# ------------------------------------------------------------------------------ kinematics

@pytest.mark.parametrize("phi, gamma", GRID)
def test_inverse_kinematics_closes_the_loop(phi, gamma):
    a, b, c, d = (np.array(v) for v in kin.axes(phi, gamma, ALPHA, BETA))
    for axis in (a, b, c, d):
        assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-14)
    assert np.dot(a, c) == pytest.approx(math.cos(ALPHA), abs=1e-14)
    assert np.dot(a, b) == pytest.approx(math.cos(ALPHA), abs=1e-14)
    assert np.dot(c, d) == pytest.approx(math.cos(BETA), abs=1e-14)
    assert np.dot(b, d) == pytest.approx(math.cos(BETA), abs=1e-14)
    theta1, theta2 = kin.inverse_kinematics(phi, gamma, ALPHA, BETA)
    opening = 0.5 * (theta1 - theta2)
    assert 0.0 < opening < math.pi  # the makers' working mode


@pytest.mark.parametrize("alpha, beta", [(ALPHA, BETA), OTHER])
def test_forward_and_inverse_kinematics_round_trip(alpha, beta):
    low, high = kin.workspace_limits(alpha, beta)
    for phi in PHIS:
        for gamma in np.linspace(low + MARGIN, high - MARGIN, 13):
            theta = kin.inverse_kinematics(phi, gamma, alpha, beta)
            back = kin.forward_kinematics(*theta, alpha, beta)
            assert back == pytest.approx((phi, gamma), abs=1e-11)
            assert kin.inverse_kinematics(*back, alpha, beta) == pytest.approx(theta, abs=1e-11)


@pytest.mark.parametrize("phi, gamma", GRID)
def test_joint_jacobian_matches_finite_differences(phi, gamma):
    step = 1e-6
    jac = np.array(kin.joint_jacobian(phi, gamma, ALPHA, BETA))
    numeric = np.empty((2, 2))
    for column, (dp, dg) in enumerate(((step, 0.0), (0.0, step))):
        plus = np.array(kin.inverse_kinematics(phi + dp, gamma + dg, ALPHA, BETA))
        minus = np.array(kin.inverse_kinematics(phi - dp, gamma - dg, ALPHA, BETA))
        numeric[:, column] = (plus - minus) / (2 * step)
    np.testing.assert_allclose(jac, numeric, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("alpha, beta", [(ALPHA, BETA), OTHER])
def test_angle_derivatives_match_finite_differences(alpha, beta):
    low, high = kin.workspace_limits(alpha, beta)
    step = 1e-5
    for gamma in np.linspace(low + 0.1, high - 0.1, 9):
        cos_a, sin_a, a1, a2 = kin.opening_angle_derivatives(gamma, alpha, beta)
        opening = kin.opening_angle(gamma, alpha, beta)
        assert (cos_a, sin_a) == pytest.approx((math.cos(opening), math.sin(opening)), abs=1e-14)
        a_plus = kin.opening_angle(gamma + step, alpha, beta)
        a_minus = kin.opening_angle(gamma - step, alpha, beta)
        assert a1 == pytest.approx((a_plus - a_minus) / (2 * step), rel=1e-8)
        a1_plus = kin.opening_angle_derivatives(gamma + step, alpha, beta)[2]
        a1_minus = kin.opening_angle_derivatives(gamma - step, alpha, beta)[2]
        assert a2 == pytest.approx((a1_plus - a1_minus) / (2 * step), rel=1e-7, abs=1e-9)
        cos_c, sin_c, c1, c2 = kin.elbow_angle_derivatives(gamma, alpha, beta)
        # the law of cosines at c: cos(gamma) = cos(alpha) cos(beta) + sin(alpha) sin(beta) cos(C)
        elbow = lambda g: math.acos((math.cos(g) - math.cos(alpha) * math.cos(beta))
                                    / (math.sin(alpha) * math.sin(beta)))
        assert c1 == pytest.approx((elbow(gamma + step) - elbow(gamma - step)) / (2 * step), rel=1e-8)
        c1_plus = kin.elbow_angle_derivatives(gamma + step, alpha, beta)[2]
        c1_minus = kin.elbow_angle_derivatives(gamma - step, alpha, beta)[2]
        assert c2 == pytest.approx((c1_plus - c1_minus) / (2 * step), rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("phi, gamma", GRID)
def test_passive_joint_angles_rotate_one_link_frame_onto_the_next(phi, gamma):
    a, b, c, d = (np.array(v) for v in kin.axes(phi, gamma, ALPHA, BETA))
    psi1, psi2, psi3 = kin.passive_joint_angles(phi, gamma, ALPHA, BETA)
    unit = lambda v: v / np.linalg.norm(v)
    np.testing.assert_allclose(rotate(unit(np.cross(a, c)), c, psi1), unit(np.cross(c, d)), atol=1e-12)
    np.testing.assert_allclose(rotate(unit(np.cross(a, b)), b, psi2), unit(np.cross(b, d)), atol=1e-12)
    np.testing.assert_allclose(rotate(unit(np.cross(c, d)), d, psi3), unit(np.cross(b, d)), atol=1e-12)
    # the elbow: psi1 = C - pi, and the mirror image limb 2 turns the other way
    cos_c = kin.elbow_angle_derivatives(gamma, ALPHA, BETA)[0]
    assert psi1 == pytest.approx(math.acos(cos_c) - math.pi, abs=1e-12)
    assert psi2 == pytest.approx(-psi1, abs=1e-12)


@pytest.mark.parametrize("phi, gamma", GRID[::7])
def test_workspace_is_invariant_under_turning_about_the_base_axis(phi, gamma):
    """Turning the pose by delta about a turns both joints by delta and leaves the Jacobian alone."""
    delta = 0.7
    t1, t2 = kin.inverse_kinematics(phi, gamma, ALPHA, BETA)
    assert kin.inverse_kinematics(phi + delta, gamma, ALPHA, BETA) == pytest.approx((t1 + delta, t2 + delta))
    assert kin.joint_jacobian(phi + delta, gamma, ALPHA, BETA) == kin.joint_jacobian(phi, gamma, ALPHA, BETA)


def test_tool_tip_lies_at_the_insertion_depth_opposite_the_tool_axis():
    for phi, gamma in GRID[::5]:
        d = np.array(kin.axes(phi, gamma, ALPHA, BETA).d)
        tip = np.array(kin.tool_tip(phi, gamma, 0.012))
        assert np.linalg.norm(tip) == pytest.approx(0.012, rel=1e-14)
        np.testing.assert_allclose(tip, -0.012 * d, atol=1e-16)
    assert kin.tool_tip(0.3, 0.8, 0.0) == (-0.0, -0.0, -0.0)


@pytest.mark.parametrize("gamma, side", [
    (0.0, "gamma -> 0"), (1e-3, "gamma -> 0"), (MARGIN / 2, "gamma -> 0"),
    (ALPHA + BETA, "alpha \\+ beta"), (ALPHA + BETA - MARGIN / 2, "alpha \\+ beta"),
    (ALPHA + BETA + 0.2, "alpha \\+ beta"), (-0.3, "gamma -> 0"),
])
def test_singular_poses_raise_workspace_error_naming_phi_gamma_and_margin(gamma, side):
    with pytest.raises(kin.WorkspaceError, match=rf"phi = 0.3 rad, gamma = .* {side}.*margin is 0.0349066") as info:
        kin.inverse_kinematics(0.3, gamma, ALPHA, BETA, margin=MARGIN)
    assert (info.value.phi, info.value.gamma, info.value.margin) == (0.3, gamma, MARGIN)
    assert info.value.distance <= MARGIN


@pytest.mark.parametrize("call", [
    lambda: kin.joint_jacobian(0.1, 0.0, ALPHA, BETA),
    lambda: kin.axes(0.1, ALPHA + BETA, ALPHA, BETA),
    lambda: kin.passive_joint_angles(0.1, -0.1, ALPHA, BETA),
    lambda: kin.inverse_kinematics(0.1, math.nan, ALPHA, BETA),
])
def test_no_function_returns_nan_at_a_singularity(call):
    with pytest.raises(kin.WorkspaceError, match="gamma"):
        call()


@pytest.mark.parametrize("theta1, theta2, pattern", [
    (0.2, 0.2, r"A = \(theta1 - theta2\)/2 = 0 rad; expected 0 < A < pi"),
    (0.0, 0.5, r"expected 0 < A < pi"),
    (4.0, -3.0, r"A = \(theta1 - theta2\)/2 = 3.5 rad; expected 0 < A < pi"),
    (2.0, -2.0, r"give no tool axis inside the workspace 0 < gamma < 1.5708 rad"),
])
def test_forward_kinematics_outside_the_working_mode(theta1, theta2, pattern):
    with pytest.raises(kin.WorkspaceError, match=pattern):
        kin.forward_kinematics(theta1, theta2, ALPHA, BETA)


def test_forward_kinematics_refuses_poses_inside_the_margin():
    theta = kin.inverse_kinematics(0.0, ALPHA + BETA - MARGIN / 4, ALPHA, BETA)
    with pytest.raises(kin.WorkspaceError, match="singularity margin is 0.0349066"):
        kin.forward_kinematics(*theta, ALPHA, BETA, margin=MARGIN)


def test_singularity_margins_are_distances_to_both_ends():
    assert kin.singularity_margins(0.3, ALPHA, BETA) == pytest.approx((0.3, ALPHA + BETA - 0.3))
    assert kin.workspace_limits(*OTHER) == pytest.approx((OTHER[1] - OTHER[0], sum(OTHER)))
