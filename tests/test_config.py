"""Checks of :mod:`wristsim.config`: defaults, overrides, user files and every kind of bad input."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import pytest

from wristsim.config import (
    MODELS_DIR,
    Config,
    ConfigError,
    load_config,
    parse_set_options,
)

SECTIONS = ("rig", "control", "sensor", "passivity", "task", "sim", "optim", "hardware",
            "human")


def _file_values() -> dict[str, dict]:
    """Every default file, read here by its own name: params/<section>.toml holds [section]."""
    out: dict[str, dict] = {}
    for path in sorted((MODELS_DIR / "params").glob("*.toml")):
        with path.open("rb") as fh:
            tables = tomllib.load(fh)
        assert list(tables) == [path.stem], f"{path.name} holds {list(tables)}"
        out[path.stem] = tables[path.stem]
    assert sorted(out) == sorted(SECTIONS)
    return out


def _raises(overrides=None, path=None) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(path, overrides=overrides)
    assert isinstance(info.value, ValueError)
    return str(info.value)


# --------------------------------------------------------------------------------------------
# defaults and overrides
# --------------------------------------------------------------------------------------------


def test_defaults_load_and_equal_the_parameter_files():
    cfg = load_config()
    assert isinstance(cfg, Config)
    files = _file_values()
    d = cfg.to_dict()
    assert set(d) == set(SECTIONS) == set(files)
    for name in SECTIONS:
        assert set(d[name]) == set(files[name]), name            # every key comes from a file
        for key, value in files[name].items():
            got = d[name][key]
            # TOML ints given for float fields come back as floats
            same_type = type(got) is type(value) or (isinstance(value, int)
                                                     and type(got) is float)
            assert got == value and same_type, (name, key)
    assert cfg.digest() == load_config().digest()                 # deterministic
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.control.kp = 1.0  # type: ignore[misc]


def test_dotted_overrides_apply_and_leave_the_rest():
    base = load_config()
    over = {"control.kp": 0.02, "control.admittance_form": "paper", "optim.pop_size": 7,
            "optim.log_scale": True, "rig.damping": 0, "sensor.cutoff_hz": 50}
    cfg = load_config(overrides=over)
    assert cfg.control.kp == 0.02
    assert cfg.control.admittance_form == "paper"
    assert cfg.optim.pop_size == 7 and type(cfg.optim.pop_size) is int
    assert cfg.optim.log_scale is True                 # the default is linear (the logged box)
    assert cfg.rig.damping == 0.0 and type(cfg.rig.damping) is float   # int accepted as float
    assert cfg.sensor.cutoff_hz == 50.0
    changed = {f"{s}.{k}" for s in SECTIONS for k, v in cfg.to_dict()[s].items()
               if base.to_dict()[s][k] != v}
    assert all(base.to_dict()[k.split(".")[0]][k.split(".")[1]] != v for k, v in over.items())
    assert changed == set(over)
    assert cfg.digest() != base.digest()
    assert base.with_overrides(over) == cfg
    # closed bounds are allowed
    edge = load_config(overrides={"control.rate_hz": 1.0, "control.kp": 100.0,
                                  "control.delay_samples": 20, "rig.damping": 10.0})
    assert edge.control.rate_hz == 1.0 and edge.control.delay_samples == 20
    # a full round trip through to_dict
    flat = {f"{s}.{k}": v for s, t in cfg.to_dict().items() for k, v in t.items()}
    assert load_config(overrides=flat) == cfg


# --------------------------------------------------------------------------------------------
# bad inputs: every kind names the key, the value and what is allowed
# --------------------------------------------------------------------------------------------

BAD = [
    # (overrides, substrings the message must contain)
    ({"foo.bar": 1}, ["unknown section", "[foo]", "rig", "optim"]),
    ({"control.kpp": 1}, ["unknown key", "control.kpp", "kp", "kd"]),
    ({"control.kp": "0.02"}, ["control.kp", "'0.02'", "number", "Nm/rad"]),
    ({"control.delay_samples": 1.5}, ["control.delay_samples", "1.5", "integer"]),
    ({"control.delay_samples": "1"}, ["control.delay_samples", "'1'", "integer"]),
    ({"control.kp": True}, ["control.kp", "True", "number"]),
    ({"control.delay_samples": True}, ["control.delay_samples", "True", "integer"]),
    ({"optim.log_scale": 1}, ["optim.log_scale", "1", "true or false"]),
    ({"optim.log_scale": "yes"}, ["optim.log_scale", "'yes'", "true or false"]),
    ({"control.admittance_form": 3}, ["control.admittance_form", "3", "string"]),
    ({"control.kp": math.nan}, ["control.kp", "nan", "finite"]),
    ({"control.kp": math.inf}, ["control.kp", "inf", "finite"]),
    ({"rig.damping": -math.inf}, ["rig.damping", "-inf", "finite"]),
    ({"control.delay_samples": math.nan}, ["control.delay_samples", "nan", "integer"]),
    ({"control.kp": 0.0}, ["control.kp", "0.0", "(0, 100]", "Nm/rad"]),
    ({"control.kp": 101}, ["control.kp", "101", "(0, 100]", "Nm/rad"]),
    ({"control.rate_hz": 0.5}, ["control.rate_hz", "0.5", "[1, 100000]", "Hz"]),
    ({"rig.damping": -1e-9}, ["rig.damping", "-1e-09", "[0, 10]", "Nms/rad"]),
    ({"control.delay_samples": 21}, ["control.delay_samples", "21", "[0, 20]", "samples"]),
    ({"control.delay_samples": -1}, ["control.delay_samples", "-1", "[0, 20]"]),
    ({"passivity.n_frequencies": 15}, ["passivity.n_frequencies", "15", "[16, 100000]"]),
    ({"rig.encoder_counts_per_rev": -1}, ["rig.encoder_counts_per_rev", "-1", "[0, 1e+09]"]),
    ({"sim.timestep": 0.1}, ["sim.timestep", "0.1", "[1e-06, 0.01]", "s"]),
    ({"control.admittance_form": "Paper"},
     ["control.admittance_form", "'Paper'", "'spring_damper'", "'paper'"]),
    ({"control.derivative_on": "velocity"},
     ["control.derivative_on", "'velocity'", "'error'", "'measurement'"]),
    ({"passivity.criterion": "colgate"}, ["passivity.criterion", "'colgate'", "'sampled'"]),
    ({"controlkp": 1}, ["'controlkp'", "section.key"]),
    ({"control.": 1}, ["'control.'", "section.key"]),
    ({"a.b.c": 1}, ["'a.b.c'", "section.key"]),
    ({"optim.B_min": 2.0}, ["optim box is empty", "B in [2, 1]"]),
    ({"optim.K_min": 10.0}, ["optim box is empty", "K in [10, 1.6]"]),           # default K_max
    ({"optim.B_max": 1e-5}, ["optim box is empty", "B in [0.05, 1e-05]"]),     # default B_min
]


@pytest.mark.parametrize(("overrides", "parts"), BAD, ids=[str(o) for o, _ in BAD])
def test_bad_override_names_key_value_and_range(overrides, parts):
    msg = _raises(overrides)
    for part in parts:
        assert part in msg, (part, msg)
    assert "overrides" in msg or "override key" in msg          # the source is named


@pytest.mark.parametrize("overrides", [{"control.kp": "0.02"}, {"control.kp": True},
                                       {"control.kp": math.nan},
                                       {"control.delay_samples": 1.5}],
                         ids=["str-for-float", "bool-for-float", "nan", "float-for-int"])
def test_type_errors_also_name_the_allowed_range(overrides):
    """``load_config``'s docstring: "the message names the key, the value and the allowed
    range". Range errors do; type and non-finite errors stop at "expected a number
    [Nm/rad]" / "must be finite" / "expected an integer" without the range."""
    msg = _raises(overrides)
    key = next(iter(overrides))
    want = {"control.kp": "(0, 100]", "control.delay_samples": "[0, 20]"}[key]
    assert want in msg, msg


def test_override_key_with_empty_section_is_malformed():
    msg = _raises({".kp": 1})
    assert "'.kp'" in msg and "section.key" in msg, msg


def test_override_section_must_be_known_even_with_valid_key():
    msg = _raises({"Control.kp": 0.02})
    assert "[Control]" in msg


# --------------------------------------------------------------------------------------------
# user TOML files
# --------------------------------------------------------------------------------------------


def test_user_file_overrides_values_and_overrides_win(tmp_path):
    path = tmp_path / "user.toml"
    path.write_text('[control]\nkp = 0.03\nadmittance_form = "paper"\n\n[optim]\npop_size = 8\n')
    base = load_config()
    cfg = load_config(path)
    assert cfg.control.kp == 0.03 and cfg.control.admittance_form == "paper"
    assert cfg.optim.pop_size == 8
    assert cfg.control.kd == base.control.kd and cfg.rig == base.rig
    cfg2 = load_config(str(path), overrides={"control.kp": 0.04})
    assert cfg2.control.kp == 0.04 and cfg2.optim.pop_size == 8


@pytest.mark.parametrize(("text", "parts"), [
    ('[control]\nkp = "fast"\n', ["control.kp", "'fast'", "number"]),
    ("[control]\nkp = 500.0\n", ["control.kp", "500.0", "(0, 100]"]),
    ("[control]\nkpp = 1.0\n", ["unknown key", "control.kpp"]),
    ("[controller]\nkp = 1.0\n", ["unknown section", "[controller]"]),
    ("control = 3\n", ["[control]", "table"]),
    ("[control]\ndelay_samples = 1.5\n", ["control.delay_samples", "1.5", "integer"]),
    ("[optim]\nB_min = 5.0\nB_max = 1.0\n", ["optim box is empty"]),
    ("[sensor]\ncutoff_hz = inf\n", ["sensor.cutoff_hz", "inf", "finite"]),
    ("[sensor]\ncutoff_hz = nan\n", ["sensor.cutoff_hz", "nan", "finite"]),
])
def test_bad_user_file_names_the_file(tmp_path, text, parts):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    msg = _raises(path=path)
    for part in parts:
        assert part in msg, (part, msg)
    assert str(path) in msg


def test_missing_file(tmp_path):
    path = tmp_path / "nope" / "absent.toml"
    msg = _raises(path=path)
    assert str(path) in msg and "does not exist" in msg


@pytest.mark.parametrize("text", ["[control\nkp = 1\n", "[control]\nkp = \n", "kp = 1 = 2\n",
                                  "[control]\nkp = 0.02\nkp = 0.03\n"])
def test_invalid_toml_file(tmp_path, text):
    path = tmp_path / "broken.toml"
    path.write_text(text)
    msg = _raises(path=path)
    assert str(path) in msg and "not valid TOML" in msg


# --------------------------------------------------------------------------------------------
# --set KEY=VALUE
# --------------------------------------------------------------------------------------------


def test_parse_set_options_types():
    got = parse_set_options([
        "control.kp=0.02", "control.admittance_form=paper", 'control.derivative_on="error"',
        "optim.log_scale=false", "optim.repair=true", "control.delay_samples=2",
        " sensor.cutoff_hz = 1e2 ", "optim.seed=-3", "task.tolerance=.5"])
    assert got == {"control.kp": 0.02, "control.admittance_form": "paper",
                   "control.derivative_on": "error", "optim.log_scale": False,
                   "optim.repair": True, "control.delay_samples": 2,
                   "sensor.cutoff_hz": 100.0, "optim.seed": -3, "task.tolerance": ".5"}
    assert type(got["control.delay_samples"]) is int and type(got["control.kp"]) is float
    assert parse_set_options(None) == {} and parse_set_options([]) == {}
    # the value keeps everything after the first '='
    assert parse_set_options(["a.b=x=y"]) == {"a.b": "x=y"}
    # later items win
    assert parse_set_options(["control.kp=1", "control.kp=2"]) == {"control.kp": 2}


def test_parse_set_options_feeds_load_config():
    over = parse_set_options(["control.kp=0.02", "control.admittance_form=paper",
                              "optim.log_scale=false"])
    cfg = load_config(overrides=over)
    assert cfg.control.kp == 0.02 and cfg.control.admittance_form == "paper"
    assert cfg.optim.log_scale is False
    # a string that is not a number reaches validation and is rejected there
    msg = _raises(parse_set_options(["control.kp=fast"]))
    assert "control.kp" in msg and "'fast'" in msg
    # "true" for a float is a bool, rejected
    assert "True" in _raises(parse_set_options(["control.kp=true"]))


@pytest.mark.parametrize("item", ["novalue", "=3", " =3", "", "   "])
def test_parse_set_options_rejects_malformed(item):
    with pytest.raises(ConfigError) as info:
        parse_set_options(["control.kp=1", item])
    msg = str(info.value)
    assert "KEY=VALUE" in msg and repr(item) in msg


def test_a_snapshot_predating_an_added_section_gets_its_shipped_defaults():
    """Ledgers stored before [hardware] and [human] existed resume with those sections'
    shipped defaults (which reproduce the behaviour before them); any other missing section
    is still an error naming it."""
    from wristsim.config import ADDED_SECTIONS

    cfg = load_config()
    old = {k: v for k, v in cfg.to_dict().items() if k not in ADDED_SECTIONS}
    assert Config.from_dict(old) == cfg
    assert cfg.human.adaptation_rate == 0.0
    with pytest.raises(ConfigError, match=r"task\.target_flexion is missing"):
        Config.from_dict({k: v for k, v in old.items() if k != "task"})


def test_a_snapshot_predating_an_added_key_gets_what_it_ran():
    """A snapshot without a key of ADDED_KEYS gets the shipped default where that default
    is the old behaviour (the task's continuous hold and fixed targets, vigor off), and what
    it ran where the default changed: the welded scene, before the open-chain one existed."""
    cfg = load_config()
    old = cfg.to_dict()
    old["sim"] = {k: v for k, v in old["sim"].items() if k != "scene"}
    old["task"] = {k: v for k, v in old["task"].items() if k not in ("hold_rule", "target_spread")}
    old["human"] = {k: v for k, v in old["human"].items() if k != "vigor"}
    got = Config.from_dict(old)
    assert cfg.sim.scene == "open" and got.sim.scene == "welded"
    assert got.task.hold_rule == "continuous" and got.task.target_spread == 0.0
    assert got.human.vigor is False
    assert got.with_overrides({"sim.scene": "open"}) == cfg


def test_adaptation_faster_than_retention_is_refused():
    """(A1) is ``k' = (a - b) k + b s``: with ``b > a`` it overshoots to negative expected
    stiffness, which no subject can hold; the config refuses it, naming both keys."""
    with pytest.raises(ConfigError, match=r"adaptation_rate = 0\.9.*adaptation_retention = 0\.3"):
        load_config(overrides={"human.adaptation_rate": 0.9, "human.adaptation_retention": 0.3})
    load_config(overrides={"human.adaptation_rate": 0.3, "human.adaptation_retention": 0.3})


# --------------------------------------------------------------------------------------------
# range messages and files that are not TOML text
# --------------------------------------------------------------------------------------------


def _ranged_fields():
    from wristsim.config import _SECTIONS

    for section, cls in _SECTIONS.items():
        for f in dataclasses.fields(cls):
            if f.metadata["lo"] is not None:
                yield section, f


@pytest.mark.parametrize(("section", "field"), list(_ranged_fields()),
                         ids=lambda x: x if isinstance(x, str) else x.name)
def test_a_range_error_ends_with_the_range_and_a_real_unit(section, field):
    """Above its range, every ranged key's message ends ``allowed range is [lo, hi] UNIT``,
    a dimensionless key's (unit ``-``) at the bracket, with no stray `` -``."""
    meta = field.metadata
    value = meta["hi"] + (1 if field.type in (int, "int") else abs(meta["hi"]) + 1.0)
    msg = _raises({f"{section}.{field.name}": value})
    bracket = "(" if meta["lo_open"] else "["
    want = f"allowed range is {bracket}{meta['lo']:g}, {meta['hi']:g}]"
    if meta["unit"] != "-":
        want += f" {meta['unit']}"
    assert msg.endswith(want), msg
    assert not msg.endswith(" -")


def test_the_range_in_a_type_error_has_no_stray_unit():
    msg = _raises({"passivity.n_frequencies": "many"})
    assert msg.endswith("expected an integer; allowed range is [16, 100000]"), msg


@pytest.mark.parametrize(("data", "part"), [
    (b"\x89PNG\r\n\x1a\n\xff\xd8", "not UTF-8 text (byte 0 is 0x89)"),
    (bytes(range(256)), "NUL bytes"),
    ("[control]\nkp = 0.03\n".encode("utf-16"), "it is UTF-16 text; save it as UTF-8"),
    ("[control]\nkp = 0.03\n".encode("utf-16-be"), "NUL bytes"),
    ("[control]\nkp = 0.03\n".encode("utf-8-sig"), "byte-order mark"),
    (None, "is a folder, expected a TOML file"),
], ids=["binary", "nul-bytes", "utf-16", "utf-16-no-bom", "utf-8-bom", "folder"])
def test_a_config_file_that_is_not_toml_text(tmp_path, data, part):
    path = tmp_path / "user.toml"
    if data is None:
        path.mkdir()
    else:
        path.write_bytes(data)
    msg = _raises(path=path)
    assert msg.startswith(f"config file {path} ") and part in msg, msg
    assert "\n" not in msg


def test_a_utf8_config_file_with_non_ascii_text_still_loads(tmp_path):
    path = tmp_path / "user.toml"
    path.write_text("# Kraft über den Sensor, µ\n[control]\nkp = 0.03\n", encoding="utf-8")
    assert load_config(path).control.kp == 0.03
