"""``gearctl train show|derive`` (issue 14.3): JSON keys, relative degrees, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gearctl.cli import build_parser, main

EXAMPLES = Path(__file__).resolve().parents[2] / "gearctl" / "examples"


def test_train_derive_json_two_stage(capsys):
    assert main(["train", "derive", str(EXAMPLES / "two_stage.toml"), "--output", "output-shaft",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["relative_degree"] == 4  # damped meshes: 2 + one per stage downstream of the first
    assert d["internal_coordinates"] == ["theta_input", "theta_intermediate"]
    assert d["operating_point"]["motor_torque_N_m"] == pytest.approx(100.0 / 7.875, rel=1e-12)
    assert len(d["internal_stability"]["eigenvalues_real_per_s"]) == 2
    assert [s["name"] for s in d["stages"]] == ["stage1", "stage2"]
    # mean stiffness, damped serial train, output shaft: the zeros are -k_j / c_j (closed form:
    # the numerator of theta_out/T_m is prod_j r r (c_j s + k_j))
    mean = d["internal_stability_mean_stiffness"]
    expected = sorted(-s["k_mean_N_per_m"] / s["damping_N_s_per_m"] for s in d["stages"])
    assert sorted(mean["eigenvalues_real_per_s"]) == pytest.approx(expected, rel=1e-9)
    assert mean["eigenvalues_imag_rad_per_s"] == pytest.approx([0.0, 0.0], abs=1e-6)


def test_train_show_and_intermediate_shaft(capsys):
    assert main(["train", "show", "three_stage", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["total_ratio"] == pytest.approx(15.75)
    assert [st["module_m"] for st in s["stages"]] == pytest.approx([2.5e-3, 3e-3, 4e-3])
    assert main(["train", "derive", "two_stage", "--output", "intermediate"]) == 0
    out = capsys.readouterr().out
    assert "relative degree: 3" in out


@pytest.mark.parametrize("edit, words", [
    (('center_distance = "166mm"', 'center_distance = "170mm"'), ["stage 'stage2'", "166"]),
    (('module = "4mm"', 'module = ["4mm", "5mm"]'), ["stage 'stage2'", "mismatched modules"]),
    (("total_ratio = 7.875", "total_ratio = 8"), ["total_ratio", "7.875"]),
    (('driven = "output"', 'driven = "outptu"'), ["stage 'stage2'", "outptu"]),
])
def test_bad_train_files_exit_2_with_one_line(tmp_path, capsys, edit, words):
    text = (EXAMPLES / "two_stage.toml").read_text()
    assert edit[0] in text
    f = tmp_path / "bad.toml"
    f.write_text(text.replace(edit[0], edit[1]))
    assert main(["train", "derive", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    for w in words:
        assert w in err


def test_train_is_in_help():
    help_text = build_parser().format_help()
    assert "train" in help_text


def test_train_simulate_json(capsys):
    assert main(["train", "simulate", "two_stage", "--law", "input-shaft", "--t-end", "20ms",
                 "--dt", "5us", "--json", "-q"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["controlled"] == "input" and s["relative_degree"] == 2
    assert set(s["te_p2p_rad"]) == {"stage1", "stage2"}
    assert main(["train", "simulate", "two_stage", "--pole", "-3", "--t-end", "1ms"]) == 2


@pytest.mark.parametrize("given", ["two_stage", "copy.toml"])
def test_pair_config_loader_refuses_a_train_file_with_a_pointed_line(tmp_path, monkeypatch,
                                                                     given):
    # `gearctl run` sends a [train] file to the train pipeline (tests/models/test_train_pipeline.py);
    # the pair configuration loader itself still refuses it in one line naming the train commands
    from gearctl.config import load_config
    from gearctl.errors import InputError

    monkeypatch.chdir(tmp_path)
    (tmp_path / "copy.toml").write_text((EXAMPLES / "two_stage.toml").read_text())
    with pytest.raises(InputError) as exc:
        load_config(given)
    assert "\n" not in str(exc.value) and "is a gear-train file" in str(exc.value)
