"""Parameter files: the rig's flat YAML and the project's own layout, read, validated and written back."""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

import pendulum
from pendulum import load_parameters, save_parameters
from pendulum.cli import main
from pendulum.core import parameter_files
from rig_reference import MODEL_1_0

Captured = pytest.CaptureFixture[str]

#: The rig's parameter file for its design C.1, model 1.0 (identified), as the rig's users write it:
#: a flat mapping, SI units, the values of the rig's README table; g = 9.81 and the motors' 6 N*m.
RIG_C1_MODEL_1_0 = """\
# design C.1, model 1.0 (identified)
m1: 0.5234602302310271
m2: 0.6255677234174437
l1: 0.2
l2: 0.3
r1: 0.2
r2: 0.25569305436052964
I1: 0.031887199591513114
I2: 0.05086984812807257
Ir: 6.287203962819607e-05
b1: 0.001
b2: 0.001
cf1: 0.16
cf2: 0.12
gr: 6
g: 9.81
tl1: 6.0
tl2: 6.0
"""
RIG_MODELS = ("double_pendulum", "acrobot", "pendubot")
needs_rig = pytest.mark.skipif(
    "double_pendulum" not in pendulum.mechanisms(), reason="the rig's models are not derived yet"
)

ARM2_DOC = """\
model: arm2
note: measured on the bench
parameters:
  m1: {value: 0.2, unit: kg}
  m2: {value: 150, unit: g}      # converted: 0.15 kg
  L1: 0.15                       # a bare number is in the model's unit
  L2: {value: 12, unit: cm}
  b1: 1e-3                       # YAML 1.2 float (PyYAML alone reads a string)
  b2: {value: 0}
  g: 9.81
"""
ARM2_VALUES = {"m1": 0.2, "m2": 0.15, "L1": 0.15, "L2": 0.12, "b1": 1e-3, "b2": 0.0, "g": 9.81}


def write(tmp_path: Path, text: str, name: str = "params.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ----------------------------------------------------------------------------- reading


def test_project_layout_with_units(tmp_path: Path) -> None:
    values = load_parameters(write(tmp_path, ARM2_DOC), "arm2")
    assert values == ARM2_VALUES and list(values) == list(pendulum.mechanism("arm2").parameter_names)
    assert all(type(v) is float for v in values.values())
    # the file names its model: model= may be left out
    assert load_parameters(write(tmp_path, ARM2_DOC)) == ARM2_VALUES


def test_toml_layout(tmp_path: Path) -> None:
    text = """\
model = "arm2"
[parameters]
m1 = {value = 200, unit = "g"}
m2 = 0.15
L1 = 0.15
L2 = {value = 120, unit = "mm"}
b1 = 1e-3
b2 = 0
g = 9.81
"""
    values = load_parameters(write(tmp_path, text, "p.toml"), "arm2")
    assert values == {**ARM2_VALUES, "m1": 0.2, "L2": 0.12}


def test_flat_layout_and_partial(tmp_path: Path) -> None:
    """The rig's layout for any model; missing names take the defaults only when asked."""
    path = write(tmp_path, "m: 0.2\nL: 0.3\ng: 9.81\nb: 0\n")
    assert load_parameters(path, "pendulum") == {"m": 0.2, "L": 0.3, "g": 9.81, "b": 0.0}
    assert pendulum.PendulumParams(**load_parameters(path, "pendulum")).m == 0.2
    short = write(tmp_path, "m: 0.2\n", "short.yaml")
    with pytest.raises(ValueError, match=r"missing L, g, b of pendulum; give them, or take their defaults"):
        load_parameters(short, "pendulum")
    assert load_parameters(short, "pendulum", partial=True) == {
        **pendulum.mechanism("pendulum").defaults,
        "m": 0.2,
    }
    marked = write(tmp_path, "model: arm3\npartial: true\nparameters: {m3: 0.3}\n", "marked.yaml")
    assert load_parameters(marked) == {**pendulum.mechanism("arm3").defaults, "m3": 0.3}


def test_the_result_is_what_the_api_takes(tmp_path: Path) -> None:
    values = load_parameters(write(tmp_path, ARM2_DOC), "arm2")
    arm2 = pendulum.mechanism("arm2")
    np.testing.assert_array_equal(arm2.params(values), list(ARM2_VALUES.values()))
    run = arm2.simulate(K=arm2.lq_gains(20, 20, 1), plant=values, controller=values, t_final=0.5)
    assert math.isfinite(run.rms_error)


def test_rig_extras_are_ignored_with_a_warning(tmp_path: Path) -> None:
    path = write(tmp_path, "m: 0.2\nL: 0.3\ng: 9.81\nb: 0\ntl1: 6\ntl2: 6.0\n")
    with pytest.warns(UserWarning, match=r"ignored tl1, the torque limit of motor 1 \[N\*m\]; tl2"):
        values = load_parameters(path, "pendulum")
    assert set(values) == {"m", "L", "g", "b"}


def test_unit_conversion_is_one_rounding(tmp_path: Path) -> None:
    """0.9 g is float(9e-4) kg: a division by 1000, not a product with the inexact 1e-3."""
    path = write(tmp_path, "model: pendulum\npartial: true\nparameters: {m: {value: 0.9, unit: g}}\n")
    assert load_parameters(path)["m"] == 9e-4 != 0.9 * 1e-3


BAD_DOCUMENTS = [
    ("", "the file is empty"),
    ("# only a comment\n", "the file is empty"),
    ("{}\n", "the file is empty"),
    ("- 0.1\n- 0.2\n", "must be a mapping of parameter names to values, got a list"),
    ("0.1\n", "must be a mapping of parameter names to values, got a float"),
    ("m: [0.1\n", "YAML syntax error at line 2"),
    ("m: 0.1\n  L: 0.2\n", "YAML syntax error at line 2, column 4"),
    ("m: 0.1\nm: 0.2\nL: 0.15\ng: 9.81\nb: 0\n", "the key 'm' is given twice"),
    ("model: pendulum\nparameters: [0.1]\n", "parameters must be a mapping"),
    ("model: pendulum\nparameters: {m: [0.1]}\n", "m must be a real number"),
    ("model: pendulum\nparameters: {m: {value: 0.1, units: kg}}\n", "m has the keys ['units']"),
    ("model: pendulum\nparameters: {m: {unit: kg}}\n", "m has no value"),
    ("model: pendulum\nparameters: {m: {value: 0.1, unit: 1}}\n", "the unit must be a string"),
    ("model: pendulum\npartial: yes please\nparameters: {}\n", "partial must be true or false"),
    ("model: pendulum\nnote: 3\nparameters: {}\n", "note must be a string"),
    ("model: pendulum\nsource: x\nparameters: {}\n", "unknown keys ['source']; the file's keys are model"),
    ("model: arm9\nparameters: {}\n", "model must be one of ['acrobot', 'arm2', "),
    ("model: arm3\nparameters: {}\n", "holds parameters of model arm3, not of pendulum"),
    ("m: .nan\nL: 0.15\ng: 9.81\nb: 0\n", "m must be finite, got nan"),
    ("m: .inf\nL: 0.15\ng: 9.81\nb: 0\n", "m must be finite, got inf"),
    ("m: 1e400\nL: 0.15\ng: 9.81\nb: 0\n", "m must be finite, got inf"),
    (
        "m: nan\nL: 0.15\ng: 9.81\nb: 0\n",
        "m must be a real number (int, float, Decimal or Fraction), got 'nan'",
    ),
    (
        "m: '0.1'\nL: 0.15\ng: 9.81\nb: 0\n",
        "m must be a real number (int, float, Decimal or Fraction), got '0.1'",
    ),
    ("m: heavy\nL: 0.15\ng: 9.81\nb: 0\n", "got 'heavy'"),
    (
        "m: true\nL: 0.15\ng: 9.81\nb: 0\n",
        "m must be a real number (int, float, Decimal or Fraction), got True",
    ),
    ("m: yes\nL: 0.15\ng: 9.81\nb: 0\n", "got True"),
    ("m: 2018-01-01\nL: 0.15\ng: 9.81\nb: 0\n", "m must be a real number"),
    (
        "m: null\nL: 0.15\ng: 9.81\nb: 0\n",
        "m must be a real number (int, float, Decimal or Fraction), got None",
    ),
    (f"m: {10**400}\nL: 0.15\ng: 9.81\nb: 0\n", "m must be finite (|m| <= 1.8e308)"),
    ("m: -0.1\nL: 0.15\ng: 9.81\nb: 0\n", "m must be > 0, got -0.1"),
    ("m: 0\nL: 0.15\ng: 9.81\nb: 0\n", "m must be > 0, got 0.0"),
    ("m: 0.1\nL: 0.15\ng: 9.81\nb: -1e-3\n", "b must be >= 0, got -0.001"),
    ("m: 0.1\nL: 0.15\ng: 9.81\nb: 0\nM: 1\n", "pendulum has no parameters M; it has m, L, g, b"),
    ("m: 0.1\nL: 0.15\ng: 9.81\nb: 0\n1: 1\n", "parameter names must be strings, got 1"),
    ("m: 0.1\nL: 0.15\ng: 9.81\nb: 0\ntl1: six\n", "tl1 must be a real number"),
    ("m: 0.1\nL: 0.15\ng: 9.81\nb: 0\ntl2: -6\n", "tl2 must be >= 0, got -6.0"),
    ("model: pendulum\nparameters: {m: {value: 0.1, unit: lb}}\n", "m must be in kg, got the unit 'lb'"),
    ("model: pendulum\nparameters: {L: {value: 0.1, unit: kg}}\n", "L must be in m, got the unit 'kg'"),
    ("model: pendulum\nparameters: {m: {value: 5e-324, unit: g}}\n", "m in kg must be > 0, got 0.0"),
]


@pytest.mark.parametrize(("text", "message"), BAD_DOCUMENTS)
def test_bad_documents(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ValueError, match=None) as caught:
        load_parameters(path, "pendulum", partial="parameters" in text)
    assert message in str(caught.value)
    assert str(caught.value).startswith(str(path)) or str(caught.value).startswith("model")
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('model = "pendulum"\n[parameters]\nm = nan\n', "m must be finite, got nan"),
        ('model = "pendulum"\n[parameters]\nm = -inf\n', "m must be finite, got -inf"),
        ('model = "pendulum"\n[parameters]\nm = true\n', "got True"),
        ('model = "pendulum"\n[parameters]\nm = 1979-05-27\n', "m must be a real number"),
        ('model = "pendulum"\n[parameters]\nm = 0.1\nm = 0.2\n', "TOML syntax error"),
        (
            'model = "pendulum"\n[parameters\n',
            "TOML syntax error: Expected ']' at the end of a table declaration (at line 2",
        ),
    ],
)
def test_bad_toml(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ValueError) as caught:
        load_parameters(write(tmp_path, text, "p.toml"), partial=True)
    assert message in str(caught.value)


def test_files_that_cannot_be_read(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_parameters(tmp_path / "missing.yaml", "pendulum")
    (tmp_path / "folder.yaml").mkdir()
    with pytest.raises(IsADirectoryError):
        load_parameters(tmp_path / "folder.yaml", "pendulum")
    with pytest.raises(ValueError, match=r"must end in \.yaml, \.yml, \.toml, got '\.txt'"):
        load_parameters(write(tmp_path, "m: 1\n", "p.txt"), "pendulum")
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (parameter_files.MAX_FILE_BYTES + 1))
    with pytest.raises(ValueError, match="larger than 1048576 bytes"):
        load_parameters(big, "pendulum")
    latin = tmp_path / "latin.yaml"
    latin.write_bytes("note: caf\xe9\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"not UTF-8 text \(byte 9\)"):
        load_parameters(latin, "pendulum")


def test_bad_arguments(tmp_path: Path) -> None:
    path = write(tmp_path, "m: 0.1\n")
    with pytest.raises(ValueError, match="does not name its model: give model="):
        load_parameters(path)
    with pytest.raises(ValueError, match=r"model must be one of \['acrobot', 'arm2'"):
        load_parameters(path, "arm9")
    with pytest.raises(ValueError, match="partial must be True or False, got 1"):
        load_parameters(path, "pendulum", partial=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="path must be a str or os.PathLike"):
        load_parameters(3, "pendulum")  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- writing


@pytest.mark.parametrize("suffix", [".yaml", ".yml", ".toml"])
@pytest.mark.parametrize("model", ["pendulum", "arm2", "arm3"])
def test_round_trip_bit_for_bit(tmp_path: Path, model: str, suffix: str) -> None:
    mech = pendulum.mechanism(model)
    rng = np.random.default_rng(20260116)
    specials = [5e-324, 1e-300, 1e300, 0.1 + 0.2, 1 / 3, 1e16, 123456789.0, 2.0**-1074 * 3]
    for trial in range(3):
        values = {
            name: (specials[(i + trial) % len(specials)] if trial else float(np.exp(rng.uniform(-30, 30))))
            for i, name in enumerate(mech.parameter_names)
        }
        values.update(
            {name: 0.0 for name, rule in mech.rules.items() if rule == "nonnegative" and trial == 2}
        )
        path = save_parameters(tmp_path / f"p{trial}{suffix}", values, model, note="trial")
        back = load_parameters(path, model)
        assert list(back) == list(mech.parameter_names)
        assert all(back[k].hex() == values[k].hex() for k in values), (values, back)


def test_saved_file_reads_with_plain_loaders(tmp_path: Path) -> None:
    """What save_parameters writes is ordinary YAML/TOML: PyYAML's own safe loader (YAML 1.1) and
    tomllib read the same numbers, and the header says where it came from."""
    import tomllib

    import yaml

    values = {"m": 1e-05, "L": 0.15, "g": 9.81, "b": 0.0}
    text = save_parameters(tmp_path / "p.yaml", values, "pendulum").read_text()
    assert text.startswith("# lq-pendulum parameter file, written by pendulum.save_parameters")
    plain = yaml.safe_load(text)
    assert plain["model"] == "pendulum" and plain["parameters"]["m"] == {"value": 1e-05, "unit": "kg"}
    toml = tomllib.loads(save_parameters(tmp_path / "p.toml", values, "pendulum").read_text())
    assert toml["parameters"]["b"] == {"value": 0.0, "unit": "N*m*s/rad"}


@pytest.mark.parametrize("suffix", [".yaml", ".toml"])
def test_note_round_trip(tmp_path: Path, suffix: str) -> None:
    note = 'run 3: "identified"\\ over 10 s\n\ttab, caf\u00e9, \u2603, \U0001f600, \x7f, \x85, \x00 end'
    path = save_parameters(
        tmp_path / f"p{suffix}", pendulum.PendulumParams().as_dict(), "pendulum", note=note
    )
    assert parameter_files.read_parameter_file(path).note == note


def test_save_refuses_bad_input(tmp_path: Path) -> None:
    good = pendulum.PendulumParams().as_dict()
    cases = [
        (dict(params=good, model="arm9"), "model must be one of"),
        (dict(params={"m": 0.1}, model="pendulum"), "params: missing L, g, b of pendulum"),
        (dict(params={**good, "M": 1}, model="pendulum"), "pendulum has no parameters ['M']"),
        (dict(params={**good, "m": -1.0}, model="pendulum"), "params: m must be > 0, got -1.0"),
        (dict(params={**good, "m": math.nan}, model="pendulum"), "params: m must be finite"),
        (dict(params={**good, "m": "0.1"}, model="pendulum"), "params: m must be a real number"),
        (dict(params=[0.1], model="pendulum"), "params must be a mapping"),
        (dict(params=good, model="pendulum", note=3), "note must be a string or None"),
        (dict(params=good, model="pendulum", note="\ud800"), "lone surrogate"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValueError) as caught:
            save_parameters(tmp_path / "p.yaml", **kwargs)  # type: ignore[arg-type]
        assert message in str(caught.value)
    with pytest.raises(ValueError, match="must end in"):
        save_parameters(tmp_path / "p.json", good, "pendulum")
    assert list(tmp_path.iterdir()) == []


def test_save_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A failed write leaves the old file whole and no temporary file behind; a new one is 0644."""
    good = pendulum.PendulumParams().as_dict()
    path = save_parameters(tmp_path / "p.yaml", good, "pendulum")
    assert path.stat().st_mode & 0o777 == 0o644
    before = path.read_bytes()

    def fail(*args: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="No space left"):
        save_parameters(path, {**good, "m": 0.3}, "pendulum")
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["p.yaml"]


# ----------------------------------------------------------------------------- the rig's own files


@needs_rig
@pytest.mark.parametrize("model", RIG_MODELS)
def test_rig_file_reads_for_each_rig_model(tmp_path: Path, model: str) -> None:
    path = write(tmp_path, RIG_C1_MODEL_1_0, "design_C.1_model_1.0.yaml")
    names = pendulum.mechanism(model).parameter_names
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        values = load_parameters(path, model)
    assert {k: values[k] for k in MODEL_1_0} == MODEL_1_0
    limits = [k for k in ("tl1", "tl2") if k in names]
    assert {k: values[k] for k in limits} == {k: 6.0 for k in limits}
    ignored = [k for k in ("tl1", "tl2") if k not in names]
    assert [str(w.message) for w in caught] == (
        [parameter_files.ignored_text(path, parameter_files.read_parameter_file(path, model))]
        if ignored
        else []
    )
    # the model's defaults are this parameter set (C.1, model 1.0)
    defaults = pendulum.mechanism(model).defaults
    assert {k: defaults[k] for k in MODEL_1_0} == MODEL_1_0
    back = load_parameters(save_parameters(tmp_path / "saved.toml", values, model, note="C.1/1.0"), model)
    assert back == values


@needs_rig
def test_rig_file_refuses_another_model(tmp_path: Path) -> None:
    path = write(tmp_path, RIG_C1_MODEL_1_0)
    with pytest.raises(ValueError, match=r"arm2 has no parameters l1, l2, r1, r2, I1, I2, Ir, cf1, cf2, gr"):
        load_parameters(path, "arm2")


def test_rig_file_refused_for_a_model_without_its_keys(tmp_path: Path) -> None:
    """Whether or not the rig's models exist: arm2 has no l1, ..., and says what it has."""
    path = write(tmp_path, RIG_C1_MODEL_1_0)
    with pytest.raises(ValueError, match=r"it has m1, m2, L1, L2, b1, b2, g$"):
        load_parameters(path, "arm2")


# ----------------------------------------------------------------------------- the CLI


def cli(capsys: Captured, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_simulate_with_params_file(capsys: Captured, tmp_path: Path) -> None:
    path = write(tmp_path, ARM2_DOC)
    summary = tmp_path / "run.json"
    code, _, err = cli(
        capsys, "simulate", "--model", "arm2", "--params", str(path), "--param", "m2=0.3",
        "--t-final", "1", "--json", str(summary),
    )  # fmt: skip
    assert code == 0 and err == "", err
    data = json.loads(summary.read_text())
    assert data["plant"] == {**ARM2_VALUES, "m2": 0.3}
    assert data["controller_model"] == pendulum.mechanism("arm2").defaults
    ctrl = save_parameters(tmp_path / "ctrl.toml", ARM2_VALUES, "arm2")
    code, _, err = cli(
        capsys, "simulate", "--model", "arm2", "--ctrl-params", str(ctrl), "--t-final", "1",
        "--json", str(summary),
    )  # fmt: skip
    assert code == 0 and err == "", err
    assert json.loads(summary.read_text())["controller_model"] == ARM2_VALUES


def test_cli_pendulum_params_file(capsys: Captured, tmp_path: Path) -> None:
    """For the paper's model the flags --m --L --g --b override the file, as --param does."""
    path = save_parameters(tmp_path / "p.yaml", {"m": 0.2, "L": 0.3, "g": 9.81, "b": 0.01}, "pendulum")
    code, out, err = cli(capsys, "analyze", "--params", str(path), "--L", "0.25")
    assert code == 0 and err == "", err
    assert out.startswith("m = 0.2, L = 0.25, g = 9.81, b = 0.01")
    summary = tmp_path / "run.json"
    code, _, err = cli(
        capsys, "simulate", "--ctrl-params", str(path), "--t-final", "1", "--json", str(summary)
    )
    assert code == 0 and err == "", err
    info = json.loads(summary.read_text())["info"]
    assert info["controller_params"] == {"m": 0.2, "L": 0.3, "g": 9.81, "b": 0.01}
    assert info["plant_params"] == pendulum.PendulumParams().as_dict()


def test_cli_analyze_and_montecarlo(capsys: Captured, tmp_path: Path) -> None:
    path = write(tmp_path, ARM2_DOC)
    code, out, err = cli(capsys, "analyze", "--model", "arm2", "--params", str(path), "--json")
    assert code == 0 and err == "", err
    assert json.loads(out)["params"] == ARM2_VALUES
    code, out, err = cli(
        capsys, "montecarlo", "--n", "2", "--model", "arm2", "--ctrl-params", str(path),
        "--t-final", "0.5", "--out", str(tmp_path / "mc"),
    )  # fmt: skip
    assert code == 0, err
    assert json.loads((tmp_path / "mc" / "montecarlo.json").read_text())["controller"]["model"] == ARM2_VALUES
    code, out, err = cli(
        capsys, "montecarlo", "--n", "2", "--model", "arm2", "--params", str(path), "--param",
        "m1=uniform:0.1:0.2", "--t-final", "0.5", "--out", str(tmp_path / "mc"),
    )  # fmt: skip
    assert code == 0, err
    assert json.loads((tmp_path / "mc" / "montecarlo.json").read_text())["nominal"] == ARM2_VALUES


def test_cli_rig_extras_note(capsys: Captured, tmp_path: Path) -> None:
    path = write(tmp_path, "m: 0.2\nL: 0.3\ng: 9.81\nb: 0\ntl1: 6\n")
    code, out, err = cli(capsys, "analyze", "--params", str(path))
    assert code == 0 and out.startswith("m = 0.2, L = 0.3")
    note = "ignored tl1, the torque limit of motor 1 [N*m]: pendulum has no such parameter"
    assert err == f"pendulum: note: {path}: {note} (simulate with tau_max)\n"


@pytest.mark.parametrize(
    ("argv", "text", "message"),
    [
        (["simulate", "--model", "arm2"], None, "--params: cannot read '{path}': No such file or directory"),
        (["simulate", "--model", "arm2"], "m1: [1\n", "--params {path}: YAML syntax error at line 2"),
        (["simulate", "--model", "arm2"], "m3: 1\n", "--params {path}: arm2 has no parameters m3; it has m1"),
        (
            ["simulate", "--model", "arm2"],
            "model: arm2\nparameters: {m1: -1}\n",
            "{path}: m1 must be > 0, got -1.0",
        ),
        (
            ["simulate", "--model", "arm2"],
            "model: arm3\nparameters: {}\n",
            "holds parameters of model arm3, not of arm2",
        ),
        (["simulate"], "model: arm2\nparameters: {}\n", "holds parameters of model arm2, not of pendulum"),
        (["analyze", "--model", "arm2"], "m1: .nan\n", "m1 must be finite, got nan"),
        (["analyze", "--model", "arm2"], "m1: 0.1\n", "missing m2, L1, L2, b1, b2, g of arm2"),
    ],
)
def test_cli_bad_files(
    capsys: Captured, tmp_path: Path, argv: list[str], text: str | None, message: str
) -> None:
    path = tmp_path / "p.yaml"
    if text is not None:
        path.write_text(text)
    code, out, err = cli(capsys, *argv, "--params", str(path))
    assert code == 2 and out == ""
    assert err.startswith("pendulum: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert message.format(path=path) in err, err


def test_cli_folder_and_ctrl_options(capsys: Captured, tmp_path: Path) -> None:
    folder = tmp_path / "folder.yaml"
    folder.mkdir()
    code, _, err = cli(capsys, "simulate", "--model", "arm2", "--ctrl-params", str(folder))
    assert code == 2 and err == f"pendulum: error: --ctrl-params: cannot read '{folder}': Is a directory\n"
    path = write(tmp_path, ARM2_DOC)
    code, _, err = cli(capsys, "analyze", "--model", "arm2", "--ctrl-params", str(path))
    assert code == 2 and "analyze has no controller's model" in err
    code, _, err = cli(capsys, "montecarlo", "--n", "2", "--params", str(path))
    assert code == 2 and "holds parameters of model arm2, not of pendulum" in err


@pytest.mark.parametrize("model", ["pendulum", "arm2"])
def test_monte_carlo_nominal_plant(model: str) -> None:
    """monte_carlo(plant=...): the parameters not drawn keep the given nominal values."""
    mech = pendulum.mechanism(model)
    plant = {**mech.defaults, mech.parameter_names[0]: 0.2, mech.parameter_names[-2]: 0.02}
    K = mech.lq_gains(20, 20, 1)
    result = pendulum.monte_carlo(
        1, model=model, plant=plant, K=K if model != "pendulum" else K[0], t_final=1
    )
    direct = mech.simulate(K=K, plant=plant, t_final=1, metric_after=0.5)
    assert result.nominal == plant
    assert result.rms_error[0] == direct.rms_error and result.max_abs_torque[0] == direct.max_abs_torque
    with pytest.raises(ValueError, match="plant: m1 must be > 0"):
        pendulum.monte_carlo(1, model="arm2", plant={"m1": -1.0})


def test_readme_example(tmp_path: Path) -> None:
    """The README's example file reads as it says (a checkout-only test: the README is not installed)."""
    readme = Path(__file__).resolve().parents[1] / "README.md"
    section = readme.read_text(encoding="utf-8").split("## Parameter files", 1)[1]
    example = section.split("```yaml\n", 1)[1].split("```", 1)[0]
    values = load_parameters(write(tmp_path, example))
    assert values == {**pendulum.mechanism("arm2").defaults, "m1": 0.12, "m2": 0.095, "b1": 4e-3}
