"""Helical stages in trains: the one-stage helical train is the helical pair's 2-DOF model, a
train file's helical stage (normal module, transverse section, axial force), errors naming it."""

from __future__ import annotations

import json
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gearctl.cli import main
from gearctl.geometry import HelicalPair
from gearctl.models import pair2dof
from gearctl.models.drivetrain import drivetrain_from_pair
from gearctl.models.train_config import load_train

EXAMPLES = Path(__file__).resolve().parents[2] / "gearctl" / "examples"
BETA = math.radians(15.0)
RNG = np.random.default_rng(1415)


@pytest.fixture(scope="module")
def helical(default_pair):
    return HelicalPair.from_spur(default_pair, BETA)


@pytest.mark.parametrize("output", ["pinion", "gear"])
def test_one_stage_helical_train_equals_the_helical_pair2dof(helical, output):
    from gearctl.stiffness import mesh_stiffness

    k = mesh_stiffness(helical, model="energy", n_points=60)
    ref = pair2dof(helical, k, output=output, load=15.0)
    train = drivetrain_from_pair(helical, k, load=15.0)
    assert train.meshes[0].helical and not drivetrain_from_pair(
        helical.transverse, k).meshes[0].helical
    sys = train.system({"pinion": "input-shaft", "gear": "output-shaft"}[output])
    for _ in range(4):
        x = RNG.standard_normal(4) * [1, 1, 400, 200]
        p = np.array([RNG.uniform(0, 50), RNG.uniform(0.8, 1.2), RNG.uniform(0, 1)])
        for attr in ("M", "k", "g", "B", "y"):
            a = np.array(ca.Function("f", [sys.x, sys.p], [getattr(sys, attr)])(x, p), dtype=float)
            b = np.array(ca.Function("f", [ref.x, ref.p], [getattr(ref, attr)])(x, p), dtype=float)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * (1 + np.abs(b).max()),
                                       err_msg=attr)
    assert sys.normal_form().relative_degree == ref.normal_form().relative_degree


def _helical_file(tmp_path, stage2: str) -> Path:
    text = (EXAMPLES / "two_stage.toml").read_text()
    assert 'center_distance = "166mm"' in text
    f = tmp_path / "helical.toml"
    f.write_text(text.replace('center_distance = "166mm"', stage2))
    return f


def test_a_helical_stage_in_a_train_file(tmp_path, capsys):
    spur = load_train(EXAMPLES / "two_stage.toml")
    f = _helical_file(tmp_path, 'helix_angle = ["15deg", "-15deg"]\ncenter_distance = "171.856mm"')
    train = load_train(f)
    m = train.meshes[1]
    assert m.helical and not train.meshes[0].helical
    assert m.pair.pinion.module == pytest.approx(4e-3)  # the normal module, as in ISO 21771
    assert m.section.pinion.module == pytest.approx(4e-3 / math.cos(BETA))
    # a helical gear's inertia is its transverse section's: bodies heavier than the spur gears'
    assert train.body("output").inertia > spur.body("output").inertia
    s = train.summary()["stages"][1]
    assert s["overlap_ratio"] == pytest.approx(30e-3 * math.sin(BETA) / (math.pi * 4e-3))
    assert s["center_distance_m"] == pytest.approx(4e-3 * 83 / (2 * math.cos(BETA)))
    rb2 = m.section.gear.base_radius
    assert s["static_axial_force_N"] == pytest.approx(100.0 / rb2 * math.tan(m.pair.base_helix_angle),
                                                      rel=1e-12)
    assert "helix_angle_rad" not in train.summary()["stages"][0]
    # one value: the driven gear gets the opposite hand
    one = load_train(_helical_file(tmp_path, 'helix_angle = "15deg"'))
    assert one.meshes[1].pair.gear.helix_angle == pytest.approx(-BETA)
    # the output shaft's relative degree is the spur train's (the helix does not change the
    # torsional structure), and the normal form derives
    assert main(["derive", "--train", str(f), "--output", "output-shaft", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["relative_degree"] == 4


def test_a_helical_stage_is_smoother_than_the_spur_stage(tmp_path, capsys):
    """The slicing stiffness of a 15 deg stage varies less than the spur stage's: stage 2's TE
    ripple under the baseline law falls (measured 2.37e-5 -> 4.24e-6 rad p2p, 1 s)."""
    f = _helical_file(tmp_path, 'helix_angle = "15deg"')
    te = {}
    for name, src in (("spur", "two_stage"), ("helical", str(f))):
        assert main(["simulate", "--train", src, "--controller", "baseline", "--integrator", "auto",
                     "--t-end", "0.6s", "--json", "-q"]) == 0
        te[name] = json.loads(capsys.readouterr().out)["te_per_stage"]["stage2"]["te_steady_p2p_rad"]
    assert te["helical"] < 0.5 * te["spur"]


@pytest.mark.parametrize("stage2, words", [
    ('helix_angle = "50deg"', ["stage 'stage2'", "(-45, 45) deg"]),
    ('helix_angle = "15deg"\ncenter_distance = "166mm"', ["stage 'stage2'", "beta 15 deg",
                                                          "171.856 mm"]),
])
def test_bad_helical_stages_are_one_line_errors(tmp_path, capsys, stage2, words):
    f = _helical_file(tmp_path, stage2)
    assert main(["train", "show", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)
