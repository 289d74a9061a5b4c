"""Helical gears (issue 14 point 4): ISO 21771 geometry, ISO 6336-1 Method B against a published
worked example, and the slicing method against the spur limit and the eps_beta trend."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

import gearctl
from gearctl.cli import main
from gearctl.errors import InputError
from gearctl.geometry import HelicalGear, HelicalPair
from gearctl.stiffness import mesh_stiffness
from gearctl.stiffness.foundation import FitDomainWarning
from gearctl.stiffness.iso6336 import iso6336_stiffness

BETA = math.radians(15.0)


def case4():
    """Table 4.2 case 4 (m 2 mm, 30/45, b 20 mm, bore d/3: inside Sainsot's fit)."""
    return gearctl.get_case("table-4.2-case-4")


def test_transverse_section_by_the_closed_forms():
    pair = HelicalPair.from_spur(gearctl.default_pair(), BETA)
    p = pair.pinion
    mn, an, z = 4e-3, math.radians(20.0), 23
    mt = mn / math.cos(BETA)
    at = math.atan(math.tan(an) / math.cos(BETA))
    assert p.transverse_module == pytest.approx(mt, rel=1e-15)
    assert p.transverse_pressure_angle == pytest.approx(at, rel=1e-15)
    assert p.transverse.base_radius == pytest.approx(mt * z * math.cos(at) / 2, rel=1e-14)
    # base helix angle: sin(beta_b) = sin(beta) cos(alpha_n), an identity independent of the code's
    assert math.sin(pair.base_helix_angle) == pytest.approx(math.sin(BETA) * math.cos(an), rel=1e-13)
    assert p.transverse.tip_radius - p.transverse.pitch_radius == pytest.approx(mn, rel=1e-13)
    # eps_beta two ways: b sin(beta)/(pi m_n) and b tan(beta_b)/p_bt
    b = 20e-3
    assert pair.overlap_ratio == pytest.approx(b * math.sin(BETA) / (math.pi * mn), rel=1e-14)
    assert pair.overlap_ratio == pytest.approx(
        b * math.tan(pair.base_helix_angle) / pair.transverse.base_pitch, rel=1e-12)
    assert pair.total_contact_ratio == pytest.approx(pair.transverse_contact_ratio + pair.overlap_ratio)
    # zero backlash: the standard centre distance for x1 + x2 = 0, m_t (z1 + z2) / 2
    assert pair.center_distance == pytest.approx(mt * 69 / 2, rel=1e-12)
    assert (p.hand, pair.gear.hand) == ("right", "left")
    # virtual teeth z / (cos^2 beta_b cos beta)
    assert p.virtual_teeth == pytest.approx(z / (math.cos(pair.base_helix_angle) ** 2 * math.cos(BETA)))


def test_zero_helix_is_the_spur_pair():
    spur = gearctl.default_pair()
    h = HelicalPair.from_spur(spur, 0.0)
    assert h.center_distance == spur.center_distance
    assert h.contact_ratio == pytest.approx(spur.contact_ratio, rel=1e-15)
    assert h.overlap_ratio == 0.0
    a, b = iso6336_stiffness(h), iso6336_stiffness(spur)
    assert a.c_gamma_alpha == pytest.approx(b.c_gamma_alpha, rel=1e-15)


@pytest.mark.parametrize("change, msg", [
    (dict(module=5e-3), "mismatched modules on one mesh"),
    (dict(helix_angle=BETA), "mismatched helix hands on one mesh"),
    (dict(helix_angle=-math.radians(20)), "mismatched helix angles on one mesh"),
    (dict(pressure_angle=math.radians(25)), "mismatched pressure angles on one mesh"),
])
def test_bad_meshes_are_one_line_errors(change, msg):
    pair = HelicalPair.from_spur(gearctl.default_pair(), BETA)
    with pytest.raises(InputError, match=msg) as info:
        HelicalPair(pair.pinion, pair.gear.evolve(**change))
    assert "\n" not in str(info.value)


def test_helix_angle_is_validated():
    with pytest.raises(InputError, match=r"'helix_angle' must be in \(-45, 45\) deg"):
        HelicalGear(module=2e-3, teeth=30, face_width=20e-3, helix_angle=math.radians(50))
    with pytest.raises(InputError, match="helix_angle"):
        HelicalGear(module=2e-3, teeth=30, face_width=20e-3, helix_angle=float("nan"))


def tr_6336_30_pair() -> HelicalPair:
    """The helical example of ISO/TR 6336-30:2017 as transcribed in the public Drivetrain code
    (github.com/gfsReboucas/Drivetrain, MATISO_6336.m, commit 2d86c6e): m_n 8 mm, alpha_n 20 deg,
    z 17/103, b 100 mm, x 0.145/0, beta 15.8 deg, a 500 mm, basic rack D (h_fP 1.4 m_n,
    rho_fP 0.39 m_n), steel E = 206 GPa. The original TR was not seen."""
    beta = math.radians(15.8)
    steel = gearctl.STEEL.evolve(youngs_modulus=206e9)
    kw = dict(module=8e-3, face_width=100e-3, pressure_angle=math.radians(20.0),
              dedendum_coefficient=1.4, root_fillet_coefficient=0.39, material=steel)
    return HelicalPair(HelicalGear(teeth=17, profile_shift=0.145, helix_angle=beta, name="pinion", **kw),
                       HelicalGear(teeth=103, helix_angle=-beta, name="gear", **kw),
                       center_distance=0.5)


def test_iso_helical_against_the_published_example():
    """Reference values of the example (same source): z_n 18.905 / 114.543, c'_th 17.85584,
    c' 12.37047, c_gamma_alpha 17.46485, c_gamma_beta 14.84512 N/(mm um)."""
    iso = iso6336_stiffness(tr_6336_30_pair())
    assert iso.virtual_teeth[0] == pytest.approx(18.905, abs=6e-4)
    assert iso.virtual_teeth[1] == pytest.approx(114.543, abs=6e-4)
    assert iso.c_prime_th == pytest.approx(17.85584, rel=2e-6)
    assert iso.c_prime == pytest.approx(12.37047, rel=2e-6)
    assert iso.c_b == pytest.approx(0.9, rel=1e-12)  # rack D: 1 + 0.5 (1.2 - 1.4)
    # c_gamma_alpha = c'(0.75 eps_alpha + 0.25): the example's tips give eps_alpha 1.5491, ours
    # (standard addendum 1.0 m_n) 1.5493
    assert iso.c_gamma_alpha == pytest.approx(17.46485, rel=5e-4)
    assert iso.c_gamma_beta == pytest.approx(14.84512, rel=5e-4)
    assert iso.c_gamma_alpha == pytest.approx(iso.c_prime * (0.75 * iso.contact_ratio + 0.25), rel=1e-14)


def test_slicing_tends_to_the_spur_curve_as_beta_goes_to_zero():
    spur = case4()
    ref = mesh_stiffness(spur, "energy-foundation", n_points=400)
    errors = []
    for beta in (math.radians(2.0), 1e-3, 1e-5):
        k = mesh_stiffness(HelicalPair.from_spur(spur, beta), "energy-foundation", n_points=400)
        errors.append(np.max(np.abs(k.k - ref.k)) / ref.mean)
    assert errors[0] > 0.05  # 2 deg already smooths the jumps
    assert errors[-1] < 2e-4 and errors[0] > errors[1] > errors[2]


@pytest.mark.parametrize("model", ["energy", "energy-foundation"])
def test_slicing_keeps_the_mean_and_averages_over_eps_beta_periods(model):
    """k_helical(theta) = mean of the transverse spur curve over a window of eps_beta periods."""
    spur = case4()
    pair = HelicalPair.from_spur(spur, math.radians(12.0))
    k = mesh_stiffness(pair, model, n_points=200, n_slices=32)
    section = mesh_stiffness(pair.transverse, model, n_points=4000)
    assert k.mean == pytest.approx(section.mean, rel=1e-4)
    # one angle by hand: 32 slice centres over eps_beta periods
    t0 = 0.3 * pair.mesh_period
    offsets = (np.arange(32) + 0.5) / 32 * pair.overlap_ratio * pair.mesh_period
    assert k.evaluate(t0) == pytest.approx(section.evaluate(t0 + offsets).mean(), rel=1e-5)


def test_eps_beta_one_gives_a_nearly_constant_stiffness():
    """The ISO/literature trend: the ripple falls from the spur value as eps_beta -> 1, where the
    window spans one whole mesh period (constant up to the slicing error ~ jump / n_slices), and
    rises again between integers."""
    spur = case4()
    mn = spur.pinion.module
    ripple = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitDomainWarning)
        for eps_beta in (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0):
            beta = math.radians(15.0)
            if eps_beta == 0.0:
                k = mesh_stiffness(spur, "energy", n_points=300)
            else:
                b = eps_beta * math.pi * mn / math.sin(beta)  # face width that gives eps_beta
                pair = HelicalPair.from_spur(spur, beta)
                pair = pair.evolve(pinion=pair.pinion.evolve(face_width=b),
                                   gear=pair.gear.evolve(face_width=b))
                assert pair.overlap_ratio == pytest.approx(eps_beta, rel=1e-12)
                k = mesh_stiffness(pair, "energy", n_points=300, n_slices=100)
            ripple[eps_beta] = (k.max - k.min) / k.mean
    assert ripple[0.0] > 0.4
    assert ripple[0.25] > ripple[0.5] > ripple[0.75] > ripple[1.0]
    assert ripple[1.0] < 0.02 and ripple[2.0] < 0.02
    assert ripple[1.5] > 5 * ripple[1.0]


def test_slicing_against_iso_helical_trend():
    """Mean slicing stiffness (energy-foundation, inside Sainsot's fit) against ISO's helical
    c_gamma_alpha b over beta = 5..30 deg: the same order, within 20 % (measured 0.98-1.12)."""
    spur = case4()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitDomainWarning)
        for deg in (5, 15, 30):
            pair = HelicalPair.from_spur(spur, math.radians(deg))
            ratio = (mesh_stiffness(pair, "energy-foundation", n_points=200).mean
                     / iso6336_stiffness(pair).c_gamma_alpha_N_per_m)
            assert 0.9 < ratio < 1.2


def test_fe_slices_of_the_transverse_section():
    pair = HelicalPair.from_spur(case4(), math.radians(10.0))
    k = mesh_stiffness(pair, "fe", positions=8, refine=0, quiet=True, n_slices=16)
    section = mesh_stiffness(pair.transverse, "fe", positions=8, refine=0, quiet=True)
    assert k.info["slice_model"] == "fe" and k.n_points == 8
    assert k.mean == pytest.approx(section.mean, rel=0.03)
    assert (k.max - k.min) < (section.max - section.min)


def test_cli_helical_json_and_errors(capsys):
    assert main(["stiffness", "--helix-angle", "15deg", "--design", "table-4.2-case-4", "--model",
                 "iso6336", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("overlap_ratio", "total_contact_ratio", "transverse_module_m",
                "transverse_pressure_angle_rad", "normal_module_m", "c_gamma_alpha_N_per_m"):
        assert key in out
    assert out["normal_module_m"] == pytest.approx(2e-3)
    assert out["transverse_module_m"] == pytest.approx(2e-3 / math.cos(BETA))
    assert main(["geometry", "--helix-angle", "15", "--json"]) == 0  # bare number: degrees
    geo = json.loads(capsys.readouterr().out)
    assert geo["helix_angle_rad"] == pytest.approx(BETA)
    assert geo["pinion"]["hand"] == "right" and geo["gear"]["hand"] == "left"
    assert geo["overlap_ratio"] == pytest.approx(20e-3 * math.sin(BETA) / (math.pi * 4e-3))
    assert main(["optimize", "gains", "--helix-angle", "15deg", "-q"]) == 2  # spur-only command
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "this command takes spur pairs" in err and "derive" in err
    for argv in (["derive", "--helix-angle", "50deg"], ["stiffness", "--slices", "8"],
                 ["geometry", "--helix-angle", "50deg"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1


def test_cli_derive_helical_pair(capsys):
    """derive --helix-angle: the transverse values, eps_beta, and the static axial mesh force of the
    6-DOF model against its closed form F_a = T2 tan(beta_b) / r_b2 (transverse base radius)."""
    argv = ["derive", "--helix-angle", "15deg", "--mesh-stiffness", "1.5e8N/m", "--load", "20N*m",
            "--json", "-q"]
    assert main([*argv, "--model", "6dof"]) == 0
    out = json.loads(capsys.readouterr().out)
    pair = HelicalPair.from_spur(gearctl.default_pair(), BETA)
    h = out["helical"]
    assert h["helix_angle_rad"] == pytest.approx(BETA)
    assert h["transverse_module_m"] == pytest.approx(pair.pinion.module / math.cos(BETA))
    assert h["overlap_ratio"] == pytest.approx(pair.overlap_ratio)
    rb2 = pair.transverse.gear.base_radius
    assert h["static_axial_force_N"] == pytest.approx(20.0 * math.tan(pair.base_helix_angle) / rb2,
                                                      rel=1e-9)
    assert out["relative_degree"] == 2 and out["n_internal"] == 14  # 16 states with z1, z2
    assert main(["derive", "--mesh-stiffness", "1.5e8N/m", "--json", "-q"]) == 0
    assert "helical" not in json.loads(capsys.readouterr().out)  # a spur pair has no such block
