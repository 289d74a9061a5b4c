"""The TOML configuration: defaults, units, line-numbered errors, examples, overrides, CLI exit 2."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gearctl
from gearctl.cli import main
from gearctl.config import (
    RunConfig,
    apply_overrides,
    config_template,
    config_to_dict,
    example_names,
    load_config,
    load_config_text,
    reference_table,
)
from gearctl.errors import InputError


def test_defaults_are_the_builtin_pair_and_thesis_settings(default_pair):
    cfg = RunConfig()
    assert cfg.gear_pair() == default_pair
    assert (cfg.controller.kp, cfg.controller.ki) == (40.0, 4.0)
    assert cfg.load.torque == 20.0
    assert cfg.integrator.dt == 1e-6 and cfg.integrator.t_end == 20.0
    assert cfg.reference.gain == 200.0
    # the reference reaches 400 rad/s: area under the unit profile (3 s trapezoid -> 2) x 200
    t, v = cfg.reference.times, cfg.reference.values
    area = sum(0.5 * (v[i] + v[i + 1]) * (t[i + 1] - t[i]) for i in range(len(t) - 1))
    assert area * cfg.reference.gain == pytest.approx(400.0)


def test_units_and_bare_numbers():
    cfg = load_config_text('[pair]\nmodule = "0.5cm"\nface_width = 25\npressure_angle = "0.4rad"\n'
                           '[load]\ntorque = "18000N*mm"\n[integrator]\ndt = "2us"\nt_end = 3\n'
                           '[material]\nyoungs_modulus = 210\n')
    assert cfg.pair.module == pytest.approx(0.005)
    assert cfg.pair.face_width == pytest.approx(0.025)  # bare number: mm
    assert cfg.pair.pressure_angle == pytest.approx(0.4)
    assert cfg.load.torque == pytest.approx(18.0)
    assert cfg.integrator.dt == pytest.approx(2e-6)
    assert cfg.integrator.t_end == 3.0
    assert cfg.material.youngs_modulus == pytest.approx(210e9)  # bare number: GPa
    pair = cfg.gear_pair()
    assert pair.pinion.module == pytest.approx(0.005)
    assert pair.pinion.material.youngs_modulus == pytest.approx(210e9)
    # base radius follows from the configured pressure angle (r_b = m z cos(phi) / 2)
    assert pair.pinion.base_radius == pytest.approx(0.005 * 23 * math.cos(0.4) / 2)


def _error(text: str) -> str:
    with pytest.raises(InputError) as info:
        load_config_text(text, source="my.toml")
    return str(info.value)


def test_unknown_key_names_key_and_line():
    msg = _error('name = "x"\n\n[pair]\nmodule = "4mm"\n# comment\nmodul = 3\n')
    assert msg.startswith("my.toml:6:")
    assert "pair.modul" in msg and "did you mean 'module'" in msg


def test_unknown_table_names_line():
    msg = _error('[pair]\nteeth = 23\n\n[controler]\nkp = 3\n')
    assert msg.startswith("my.toml:4:") and "controler" in msg


def test_wrong_unit_names_key_and_line():
    msg = _error('[load]\nseed = 1\ntorque = "20N"\n')
    assert msg.startswith("my.toml:3:")
    assert "load.torque" in msg and "torque unit" in msg


def test_out_of_range_names_key_line_and_range():
    msg = _error('[controller]\nkp = 40\nki = -4\n')
    assert msg.startswith("my.toml:3:")
    assert "controller.ki" in msg and "in (0, 1e+12]" in msg and "-4" in msg
    msg = _error('[pair]\npressure_angle = "50deg"\n')
    assert msg.startswith("my.toml:2:") and "pair.pressure_angle" in msg and "45" in msg


def test_dotted_keys_and_inline_tables_are_located():
    assert _error('load.torque = "3m"\n').startswith("my.toml:1:")
    assert _error('pair = { module = "4mm", teeth = "x" }\n').startswith("my.toml:1:")


def test_malformed_toml_names_the_line():
    msg = _error('[pair]\nmodule = "4mm"\nteeth = = 3\n')
    assert msg.startswith("my.toml:3:") and "malformed TOML" in msg


def test_bad_choices_and_lists():
    assert "controller.laws[1]" in _error('[controller]\nlaws = ["gear", "pid"]\n')
    assert "simulation.cases[0]" in _error('[simulation]\ncases = [4]\n')
    assert "reference.values" in _error('[reference]\ntimes = [0, 1, 2]\nvalues = [0, 1]\n')
    assert "strictly increasing" in _error('[reference]\ntimes = [0, 2, 1]\nvalues = [0, 1, 1]\n')
    assert "design.kp_max" in _error('[design]\nkp_min = 50\nkp_max = 10\n')


def test_invalid_geometry_is_an_input_error_naming_the_table():
    cfg = load_config_text('[pair]\nteeth = 5\n', source="g.toml")
    with pytest.raises(InputError, match=r"g\.toml: \[pair\]"):
        cfg.gear_pair()


def test_shipped_examples_load():
    names = example_names()
    for required in ("case1", "case2", "case3", "table-4.2"):
        assert required in names
    assert load_config("case1").simulation.cases == (1,)
    assert load_config("case2").simulation.cases == (2,)
    assert load_config("case3").load.hold == pytest.approx(0.01)
    t42 = load_config("table-4.2").gear_pair()
    assert t42 == gearctl.get_case("table-4.2-case-5")


def test_template_round_trips_to_the_defaults():
    cfg = load_config_text(config_template(), source="template.toml")
    default = RunConfig()
    assert cfg.gear_pair() == default.gear_pair()
    assert dataclasses.replace(cfg, pair=default.pair) == default
    # every key appears in the reference table of the docs
    table = reference_table()
    for section in ("pair", "material", "stiffness", "load", "reference", "controller", "design",
                    "integrator", "simulation"):
        for f in dataclasses.fields(getattr(default, section)):
            assert f"`{section}.{f.name}`" in table


def test_overrides_validate_and_keep_si_values():
    cfg = RunConfig()
    same = apply_overrides(cfg, {})
    assert same == cfg  # SI values survive the dict round trip (no re-scaling of bare numbers)
    new = apply_overrides(cfg, {"load.torque": "22N*m", "controller.kp": 30, "pair": "table-4.2-case-2"})
    assert new.load.torque == 22.0 and new.controller.kp == 30.0
    assert new.gear_pair() == gearctl.get_case("table-4.2-case-2")
    with pytest.raises(InputError, match=r"load\.torqe"):
        apply_overrides(cfg, {"load.torqe": 3})
    with pytest.raises(InputError, match=r"controller\.kp"):
        apply_overrides(cfg, {"controller.kp": "-1"})


def test_quick_shortens_horizon():
    q = RunConfig().quick()
    assert q.integrator.t_end == pytest.approx(1.5)
    assert q.integrator.dt >= 1e-5
    assert q.design.grid <= 15


@pytest.mark.parametrize("text, fragment", [
    ("[pair\nmodule = 3\n", "bad.toml:1: malformed TOML"),
    ("[pair]\nmodle = 3\n", "bad.toml:2: unknown key 'pair.modle'"),
    ('[load]\ntorque = "20kg"\n', "bad.toml:2: 'load.torque' has unknown torque unit"),
    ("[integrator]\ndt = 1\n", "bad.toml:2: 'integrator.dt' must be in"),
])
def test_cli_config_errors_exit_2_with_one_line(tmp_path, capsys, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    status = main(["run", str(path), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and fragment in lines[0], err
    assert not out.exists()  # nothing written, not even the directory


def test_cli_missing_config_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml"), "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_cli_config_template(capsys):
    assert main(["run", "--config-template"]) == 0
    text = capsys.readouterr().out
    assert load_config_text(text).gear_pair() == gearctl.default_pair()


def test_docs_config_reference_is_current():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "running.md").read_text(encoding="utf-8")
    block = doc.split("<!-- config-reference:start -->")[1].split("<!-- config-reference:end -->")[0]
    assert block.strip() == reference_table().strip()


def test_controller_gains_override():
    from gearctl.config import _gain_count

    n = _gain_count("gear")
    gains = [24389.0, 2523.0, 87.0, 1.5][:n] + [1.0] * max(0, n - 4)
    cfg = load_config_text(f'[controller]\nlaws = ["gear"]\ngains = {gains}\n')
    assert cfg.controller.gains == tuple(gains)
    with pytest.raises(InputError, match=r"controller\.gains\[1\]"):
        load_config_text("[controller]\ngains = [1, -2]\n")


# --------------------------------------------------------------------------- reliability (issue 13)

def test_defaults_follow_gearctl_defaults(monkeypatch):
    """Every default that exists in gearctl.defaults is read from there (issue 12/13)."""
    from gearctl import defaults

    cfg = RunConfig()
    assert cfg.stiffness.plant == defaults.PLANT_MODEL
    assert cfg.simulation.plant == defaults.PLANT
    assert cfg.load.knowledge == defaults.LOAD_KNOWLEDGE
    assert cfg.controller.damping_ratio == defaults.DAMPING_RATIO
    assert (cfg.integrator.method, cfg.integrator.dt, cfg.integrator.rtol, cfg.integrator.t_end) == (
        defaults.METHOD, defaults.DT, defaults.RTOL, defaults.T_END)
    assert cfg.design.speed == defaults.REFERENCE_SPEED
    # the storage rate follows default_output_rate of the pair's pinion and the top reference speed
    pair = cfg.gear_pair()
    top = 200.0 * (0.5 + 1.0 + 0.5)  # integral of the default trapezoidal acceleration profile
    assert cfg.integrator.output_rate == defaults.default_output_rate(pair.pinion.teeth, top)
    other = apply_overrides(cfg, {"pair.teeth": 40, "reference.gain": 300})
    assert other.integrator.output_rate == defaults.default_output_rate(40, 1.5 * top)
    explicit = load_config_text('[integrator]\noutput_rate = "5kHz"\n')
    assert explicit.integrator.output_rate == 5e3
    assert apply_overrides(explicit, {"pair.teeth": 40}).integrator.output_rate == 5e3


@pytest.mark.parametrize("text, key, what", [
    ('[integrator]\ndt = "5ms"\nt_end = "1ms"\n', "integrator.dt", "< integrator.t_end"),
    ('[integrator]\ndt = "1e-300s"\n', "integrator.dt", "[1e-09 s"),
    ('[load]\nhold = "1e-300s"\n', "load.hold", "[1e-06 s"),
    ('[integrator]\noutput_rate = "1e-9Hz"\n', "integrator.output_rate", "[0.01 Hz"),
    ('[integrator]\noutput_rate = "0.01Hz"\nt_end = "2s"\n', "integrator.output_rate", "at least one"),
    ('[integrator]\noutput_rate = "2000kHz"\n', "integrator.output_rate", "1/dt"),
    ('[integrator]\noutput_rate = "1000kHz"\ndt="1us"\nt_end="3000s"\n', "integrator.output_rate", "samples"),
    ('[integrator]\nrtol = 10\n', "integrator.rtol", "1e-12"),
    ('[integrator]\nrtol = 1e-300\n', "integrator.rtol", "1e-12"),
    ('[stiffness]\nplant = "fe"\nfe = "no"\n', "stiffness.plant", "'stiffness.fe' is 'no'"),
    ('[stiffness]\nplant = "energy"\ncontroller = "fe"\nfe = "no"\n', "stiffness.controller",
     "'stiffness.fe' is 'no'"),
    ('[controller]\nkp = 1e300\n', "controller.kp", "1e+06"),
    ('[controller]\ngains = [1e300, 1, 1]\nlaws = ["gear"]\n', "controller.gains[0]", "1e+20"),
    ('[load]\nfrequency = "1e300Hz"\n', "load.frequency", "10000 Hz]"),
    ('[load]\nfrequency = "1kHz"\n[integrator]\ndt = "100us"\n', "load.frequency", "0.05/dt"),
    ('[simulation]\ncases = [1, 1]\n', "simulation.cases", "more than once"),
    ('[controller]\nlaws = ["gear", "pinion", "gear"]\n', "controller.laws", "more than once"),
    ('[reference]\ngain = 1e300\n', "reference.gain", "1e+06"),
    ('[reference]\ngain = 1e5\ntimes=[0, 1]\nvalues=[1, 1]\n', "reference", "1e5 rad/s"),
    ('[design]\nspeed = "1e300rad/s"\n', "design.speed", "100000 rad/s]"),
    ('[load]\nseed = -1\n', "load.seed", "[0, "),
    ('[simulation]\nquick_dt = "5ms"\nquick_t_end = "1ms"\n', "simulation.quick_dt", "quick_t_end"),
])
def test_whole_config_is_validated_at_load(text, key, what):
    """Issues 13.15/13.16: a config that loads also runs; the error names key, range and line."""
    with pytest.raises(InputError) as info:
        load_config_text(text, source="bad.toml")
    msg = str(info.value)
    assert msg.startswith("bad.toml:") and key in msg and what in msg, msg


def test_gains_count_is_the_laws_gain_count():
    """The number of gains must be gain_count(law) of every simulated law (laws engineer's API)."""
    from gearctl.config import _gain_count

    try:
        from gearctl.sim.controllers import gain_count
    except ImportError:  # pragma: no cover - before the laws engineer's gain_count lands
        gain_count = _gain_count
    for law in ("baseline", "pinion", "gear"):
        n = gain_count(law)
        ok = load_config_text(f'[controller]\nlaws = ["{law}"]\ngains = {[1.0] * n}\n')
        assert len(ok.controller.gains) == n
        with pytest.raises(InputError, match=rf"has {n + 1} entries.*'{law}' takes {n}"):
            load_config_text(f'[controller]\nlaws = ["{law}"]\ngains = {[1.0] * (n + 1)}\n')
    if gain_count("pinion") != gain_count("gear"):
        with pytest.raises(InputError, match=r"controller\.gains"):
            load_config_text('[controller]\nlaws = ["pinion", "gear"]\ngains = [1, 2]\n')


def test_toml_edge_cases_are_one_line_errors(tmp_path):
    """Issue 13.14: deep nesting, a FIFO, a link to /dev/zero, a huge file, a symlink loop, a BOM."""
    import os

    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    zero = tmp_path / "zero.toml"
    zero.symlink_to("/dev/zero")
    huge = tmp_path / "huge.toml"
    huge.write_text("# " + "x" * (2 << 20) + "\n")
    loop_a, loop_b = tmp_path / "a.toml", tmp_path / "b.toml"
    loop_a.symlink_to(loop_b)
    loop_b.symlink_to(loop_a)
    dangling = tmp_path / "dangling.toml"
    dangling.symlink_to(tmp_path / "nowhere.toml")
    latin = tmp_path / "latin.toml"
    latin.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    for path, what in ((deep, "nested too deeply"), (fifo, "named pipe"), (zero, "device"),
                       (huge, "at most"), (loop_a, "symbolic link loop"), (dangling, "does not exist"),
                       (latin, "not UTF-8"), (tmp_path, "directory")):
        with pytest.raises(InputError, match=what):
            load_config(path)
    bom = tmp_path / "bom.toml"
    bom.write_bytes("\ufeff[load]\ntorque = 18\n".encode())
    assert load_config(bom).load.torque == 18.0


_names = st.text(st.characters(blacklist_categories=("Cs",)), max_size=40)


@given(name=_names, material=_names, torque=st.floats(0.0, 1e6, allow_nan=False),
       dt=st.floats(1e-9, 1e-2, allow_nan=False), kp=st.floats(1e-6, 1e6, allow_nan=False,
                                                               exclude_min=True))
@settings(max_examples=60, deadline=None)
def test_written_toml_reads_back_the_same_config(name, material, torque, dt, kp):
    """Issue 13.12: any name (quotes, backslashes, newlines, a crafted table) round-trips exactly."""
    cfg = apply_overrides(RunConfig(), {"load.torque": torque, "integrator.dt": f"{dt!r}s",
                                        "controller.kp": kp})
    cfg = dataclasses.replace(cfg, name=name, material=dataclasses.replace(cfg.material, name=material))
    back = load_config_text(config_template(cfg))
    assert back.name == name and back.material.name == material
    assert back.load.torque == cfg.load.torque and back.integrator.dt == cfg.integrator.dt
    assert back.controller.kp == cfg.controller.kp
    assert back.integrator.output_rate == cfg.integrator.output_rate
    assert back.gear_pair() == cfg.gear_pair()
    skip = {"pair"}
    a, b = (config_to_dict(c) for c in (cfg, back))
    assert {k: v for k, v in a.items() if k not in skip} == {k: v for k, v in b.items() if k not in skip}


def test_crafted_name_cannot_inject_a_table():
    evil = 'x"\n[load]\ntorque = 99\n#'
    back = load_config_text(config_template(dataclasses.replace(RunConfig(), name=evil)))
    assert back.name == evil and back.load.torque == 20.0
    assert load_config_text(config_template(dataclasses.replace(RunConfig(), name="C:\\temp\\new"))).name == (
        "C:\\temp\\new")


@pytest.mark.parametrize("times, values, t_end, top", [
    ([0, 1, 2, 3], [0, 1, 1, 0], 20.0, 400.0),   # the thesis' trapezoid: 200 x (0.5 + 1 + 0.5)
    ([0, 1], [1, 1], 2.0, 400.0),                # held after the last breakpoint: 200 x 2
    ([0, 1, 2], [1, -1, 0], 5.0, 100.0),         # extremes at the zero crossing and the end
    ([0, 1, 2, 3], [0, 1, 1, 0], 1.0, 100.0),    # the horizon ends during the ramp: 200 x 1/2
])
def test_top_reference_speed_is_the_exact_integral(times, values, t_end, top):
    from gearctl.config import top_reference_speed

    text = f"[reference]\ntimes = {times}\nvalues = {values}\n[integrator]\nt_end = {t_end}\n"
    cfg = load_config_text(text)
    assert top_reference_speed(cfg) == pytest.approx(top, rel=1e-12)


# --------------------------------------------------------------------------- [drive] (issue 15.8)

def test_drive_table_loads_to_drive_options_with_units():
    from gearctl.drive.options import DriveOptions

    assert load_config_text("").drive is None  # absent: no drive section
    cfg = load_config_text('[drive]\nsample_time = "100us"\ndelay = 1\ntorque_limit = "30N*m"\n'
                           'current_bandwidth = "2kHz"\nencoder_counts = 131072\n'
                           'speed_filter_bandwidth = "1.5kHz"\nmeasure = "both"\n')
    opts = cfg.drive.options()
    assert isinstance(opts, DriveOptions)
    assert opts.sample_time == pytest.approx(1e-4, rel=1e-12)
    assert (opts.delay, opts.torque_limit, opts.encoder_counts) == (1, 30.0, 131072)
    assert opts.current_bandwidth == 2000.0 and opts.speed_filter_bandwidth == 1500.0
    assert load_config_text('[drive]\ntorque_limit = "300N*mm"\n').drive.torque_limit == pytest.approx(0.3)
    # the table survives the template and overrides (what `gearctl run` writes as config.toml)
    assert load_config_text(config_template(cfg)).drive == cfg.drive
    assert apply_overrides(cfg, {"drive.delay": 0}).drive.delay == 0
    assert load_config_text(config_template()).drive is None


@pytest.mark.parametrize("text, key", [
    ('sample_time = "-1us"', "drive.sample_time"),
    ('sample_time = "15us"', "drive.sample_time"),  # not a multiple of quick_dt = 10 us
    ("delay = 2", "drive.delay"),
    ("delay = -1", "drive.delay"),
    ("encoder_counts = 3", "drive.encoder_counts"),
    ('torque_limit = "-3N*m"', "drive.torque_limit"),
    ('current_bandwidth = "-2kHz"', "drive.current_bandwidth"),
    ("torque_rate_limit = -1", "drive.torque_rate_limit"),
    ("encoder_noise_counts = 1", "drive.encoder_noise_counts"),  # noise without an encoder
    ('observer = "kalman"', "drive.observer"),
    ('measure = "pinion"', "drive.measure"),  # the gear law without an observer
    ("sampletime = 1e-4", "drive.sampletime"),
])
def test_bad_drive_values_are_one_line_errors_naming_the_key(text, key):
    with pytest.raises(InputError) as exc:
        load_config_text(f'[controller]\nlaws = ["baseline", "gear"]\n[drive]\n{text}\n',
                         source="d.toml")
    message = str(exc.value)
    assert "\n" not in message
    assert f"'{key}'" in message
    assert message.startswith("d.toml:4:")


def test_an_observer_for_the_baseline_alone_is_refused_naming_the_key():
    # issue 15: "an observer asked for a law that does not need one" is an error in run as in simulate
    text = '[controller]\nlaws = ["baseline"]\n[drive]\nobserver = "ekf"\n'
    with pytest.raises(InputError) as exc:
        load_config_text(text, source="d.toml")
    message = str(exc.value)
    assert "\n" not in message and "'drive.observer'" in message and "baseline" in message
    assert message.startswith("d.toml:4:")
    # with a model-based law beside it the same observer is valid
    assert load_config_text(text.replace('["baseline"]', '["baseline", "pinion"]')).drive.observer == "ekf"
