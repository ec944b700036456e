"""Parameter files: a rig's identified parameters, or this project's own format, read into what
``params=``, ``plant=`` and ``controller=`` take, and written back.

Two layouts are read, from YAML (``.yaml``, ``.yml``) or TOML (``.toml``):

- **flat**, the double-pendulum rig's own files: a mapping of parameter names to plain numbers in
  the model's units (SI), e.g. ``m1: 0.5234602302310271``. Its torque limits ``tl1``, ``tl2`` are
  read when the model has them as parameters and are otherwise ignored (see :data:`RIG_EXTRAS`):
  they are the rig's motor limits, which a simulation takes as ``tau_max``, not model parameters.
- **the project's**, what :func:`save_parameters` writes: a mapping with the keys ``model`` (the
  model's name), ``parameters`` and optionally ``partial`` (true: parameters not given take the
  model's defaults) and ``note`` (where the values came from)::

      model: arm2
      note: identified from run 3
      parameters:
        m1: {value: 0.1, unit: kg}
        L1: 0.15            # a bare number is in the model's unit

In both, a value is a bare number in the model's unit or ``{value: X, unit: U}``; a unit other
than the model's is refused unless it is in :data:`UNIT_CONVERSIONS` (g, mm, cm). Every value is
checked by the model's rules (finite; > 0 or >= 0); a key the model does not have is refused with
the list of those it has; a file that names another model than the caller's is refused.

YAML is read as YAML 1.2 reads numbers: ``1e-3`` is a float (PyYAML alone, on YAML 1.1, reads it as
the string "1e-3"), and a key given twice is refused (PyYAML alone keeps the last).
"""

from __future__ import annotations

import os
import re
import tomllib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from pendulum import _generated
from pendulum.core._checks import scalar_with_rule, shown
from pendulum.core._outputs import write_text
from pendulum.core.backends import metadata

#: The layouts' file types, by suffix.
SUFFIXES = {".yaml": "yaml", ".yml": "yaml", ".toml": "toml"}
#: A parameter file is a few hundred bytes: anything this large is not one, and is not read.
MAX_FILE_BYTES = 1 << 20
#: Keys of the rig's files that are not parameters of every model: read when the model has them,
#: otherwise ignored (and reported: a warning from load_parameters, a note from the CLI).
RIG_EXTRAS = {"tl1": "torque limit of motor 1 [N*m]", "tl2": "torque limit of motor 2 [N*m]"}
#: The units converted into a model's unit: model unit -> {file unit: divisor}. A value in the
#: file's unit is divided by the divisor (one correctly rounded division: 0.1 g is 1e-4 kg exactly
#: as float(1e-4) is). Every other unit that is not the model's own is refused.
UNIT_CONVERSIONS: dict[str, dict[str, float]] = {"kg": {"g": 1000.0}, "m": {"mm": 1000.0, "cm": 100.0}}
#: The top-level keys of the project's layout.
TOP_KEYS = ("model", "note", "partial", "parameters")
_ENTRY_KEYS = ("value", "unit")
HEADER = (
    "# lq-pendulum parameter file, written by pendulum.save_parameters; pendulum.load_parameters reads it"
)


# ----------------------------------------------------------------------------- reading


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 exponent floats and duplicate keys refused."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: PyYAML's own message says so below
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {shown(key)} is given twice", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep)


# 1e-3, 2E+5, -1_0e3: PyYAML's YAML 1.1 float pattern needs a dot and reads these as strings
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


@dataclass(frozen=True)
class ParameterFile:
    """A parameter file as read: the model's values and what the file said besides."""

    model: str
    values: dict[str, float]  # every parameter of the model, in its order
    note: str | None
    ignored: tuple[str, ...]  # keys of RIG_EXTRAS the model does not have


def _models() -> list[str]:
    return sorted(_generated.models())


def _check_model(name: str, value: Any) -> str:
    if not isinstance(value, str) or value not in _generated.models():
        raise ValueError(f"{name} must be one of {_models()}, got {shown(value)}")
    return value


def _file_layout(path: Path) -> str:
    layout = SUFFIXES.get(path.suffix.lower())
    if layout is None:
        raise ValueError(
            f"{path}: a parameter file must end in {', '.join(SUFFIXES)}, got {path.suffix or 'no suffix'!r}"
        )
    return layout


def _read_document(path: Path) -> Any:
    """The parsed file; OSError when it cannot be read, ValueError when it is not YAML/TOML."""
    layout = _file_layout(path)
    with open(path, "rb") as handle:  # a folder or a missing file: the OSError says which
        data = handle.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise ValueError(f"{path}: larger than {MAX_FILE_BYTES} bytes, not a parameter file")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not UTF-8 text (byte {error.start})") from None
    if layout == "toml":
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise ValueError(f"{path}: TOML syntax error: {error}") from None
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None) or getattr(error, "context_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error)
        raise ValueError(f"{path}: YAML syntax error{where}: {' '.join(str(problem).split())}") from None


def _checked(label: str, name: str, value: Any, rule: str) -> float:
    """``value`` as a float by ``rule`` (see _checks); the message names the file and the parameter."""
    try:
        return scalar_with_rule(name, value, rule)
    except ValueError as error:
        raise ValueError(f"{label}: {error}") from None


def _entry(label: str, name: str, raw: Any, unit: str, rule: str) -> float:
    """One parameter's value in the model's unit, checked by its rule."""
    given_unit = unit
    if isinstance(raw, Mapping):
        unknown = [key for key in raw if key not in _ENTRY_KEYS]
        if unknown:
            raise ValueError(
                f"{label}: {name} has the keys {shown(unknown)}; an entry is a number or "
                f"{{value: X, unit: U}} with only those keys"
            )
        if "value" not in raw:
            raise ValueError(f"{label}: {name} has no value: write {{value: X, unit: {unit}}} or a number")
        given_unit = raw.get("unit", unit)
        if not isinstance(given_unit, str):
            raise ValueError(f"{label}: {name}: the unit must be a string, got {shown(given_unit)}")
        raw = raw["value"]
    value = _checked(label, name, raw, rule)
    if given_unit.strip() != unit:
        divisor = UNIT_CONVERSIONS.get(unit, {}).get(given_unit.strip())
        if divisor is None:
            raise ValueError(f"{label}: {name} must be in {unit}, got the unit {given_unit!r}")
        value = value / divisor
        _checked(label, f"{name} in {unit}", value, rule)  # 5e-324 g underflows to 0 kg
    return value


def read_parameter_file(
    path: str | os.PathLike[str], model: str | None = None, *, partial: bool = False
) -> ParameterFile:
    """Read a parameter file (see the module docstring); see :func:`load_parameters`."""
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"path must be a str or os.PathLike, got {shown(path)}")
    if model is not None:
        _check_model("model", model)
    if not isinstance(partial, bool):
        raise ValueError(f"partial must be True or False, got {shown(partial)}")
    file = Path(path)
    label = str(file)
    document = _read_document(file)
    if document is None or (isinstance(document, Mapping) and not document):
        raise ValueError(f"{label}: the file is empty; it must be a mapping of parameter names to values")
    if not isinstance(document, Mapping):
        raise ValueError(
            f"{label}: the file must be a mapping of parameter names to values, "
            f"got a {type(document).__name__}"
        )
    note = None
    if "parameters" in document:  # the project's layout
        unknown = [key for key in document if key not in TOP_KEYS]
        if unknown:
            raise ValueError(
                f"{label}: unknown keys {shown(unknown)}; the file's keys are {', '.join(TOP_KEYS)}"
            )
        named = document.get("model")
        if named is not None:
            _check_model(f"{label}: model", named)
            if model is not None and named != model:
                raise ValueError(f"{label} holds parameters of model {named}, not of {model}")
            model = named
        marked = document.get("partial", False)
        if not isinstance(marked, bool):
            raise ValueError(f"{label}: partial must be true or false, got {shown(marked)}")
        partial = partial or marked
        note = document.get("note")
        if note is not None and not isinstance(note, str):
            raise ValueError(f"{label}: note must be a string, got {shown(note)}")
        entries = document["parameters"]
        if not isinstance(entries, Mapping):
            raise ValueError(
                f"{label}: parameters must be a mapping of parameter names to values, got {shown(entries)}"
            )
    else:  # flat: the rig's layout
        entries = document
    if model is None:
        raise ValueError(f"{label} does not name its model: give model= (one of {_models()})")
    meta = metadata(model)
    names = [row[0] for row in meta.PARAMETERS]
    bad = [key for key in entries if not isinstance(key, str)]
    if bad:
        raise ValueError(
            f"{label}: parameter names must be strings, got {shown(bad[0])}; {model} has {', '.join(names)}"
        )
    ignored = tuple(key for key in entries if key in RIG_EXTRAS and key not in names)
    unknown = [key for key in entries if key not in names and key not in ignored]
    if unknown:
        raise ValueError(
            f"{label}: {model} has no parameters {', '.join(unknown)}; it has {', '.join(names)}"
        )
    given = {
        name: _entry(label, name, entries[name], unit, rule)
        for name, unit, _, rule, _ in meta.PARAMETERS
        if name in entries
    }
    for key in ignored:  # not used, but a typo in them is still one
        _entry(label, key, entries[key], "N*m", "nonnegative")
    missing = [name for name in names if name not in given]
    if missing and not partial:
        raise ValueError(
            f"{label}: missing {', '.join(missing)} of {model}; give them, or take their defaults with "
            "partial: true in the file (partial=True, the API)"
        )
    values = {
        name: given[name] if name in given else float(default) for name, _, default, _, _ in meta.PARAMETERS
    }
    return ParameterFile(model, values, note, ignored)


def load_parameters(
    path: str | os.PathLike[str], model: str | None = None, *, partial: bool = False
) -> dict[str, float]:
    """The parameters in a file, as ``params=``, ``plant=`` and ``controller=`` of
    :class:`pendulum.Mechanism` take them (and ``pendulum.PendulumParams(**values)`` for the paper's
    API).

    Parameters
    ----------
    path
        A ``.yaml``/``.yml`` or ``.toml`` file: the rig's flat mapping of names to numbers, or the
        project's layout with ``model`` and ``parameters`` (see :mod:`pendulum.core.parameter_files`).
    model
        The model the parameters are for, one of :func:`pendulum.mechanisms`; required for a file
        that does not name its model. A file that names another one is refused.
    partial
        Let parameters missing from the file take the model's defaults (a file can say the same
        with ``partial: true``); otherwise a missing parameter is refused.

    Returns
    -------
    dict
        Every parameter of the model, in its order, in the model's units.

    Raises
    ------
    OSError
        The file cannot be read (missing, a folder, no permission).
    ValueError
        Not YAML/TOML (with the line), not a mapping, a key the model does not have (the message
        lists those it has), a missing parameter, a value that is not a finite real number or breaks
        its rule (> 0 or >= 0), a unit other than the model's and not convertible, or another model.

    Warns
    -----
    UserWarning
        The rig's torque limits (tl1, tl2) were in the file and the model does not have them: they
        are ignored.
    """
    read = read_parameter_file(path, model, partial=partial)
    if read.ignored:
        warnings.warn(ignored_text(path, read), UserWarning, stacklevel=2)
    return read.values


def ignored_text(path: str | os.PathLike[str], read: ParameterFile) -> str:
    """What :func:`load_parameters` says of the rig's keys it ignored."""
    what = "; ".join(f"{key}, the {RIG_EXTRAS[key]}" for key in read.ignored)
    return f"{os.fspath(path)}: ignored {what}: {read.model} has no such parameter (simulate with tau_max)"


# ----------------------------------------------------------------------------- writing


def _number(value: float) -> str:
    """``repr(value)`` (which reads back bit for bit), with a dot before any exponent: YAML 1.1
    readers (PyYAML's own) take 1e-05 for a string, 1.0e-05 for a float."""
    text = repr(value)
    mantissa, e, exponent = text.partition("e")
    if e and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def _quoted(text: str) -> str:
    """A double-quoted string that YAML and TOML read back the same: backslash, quote and every
    unprintable character escaped."""
    out = []
    for char in text:
        if char in '"\\':
            out.append("\\" + char)
        elif char.isprintable():
            out.append(char)
        else:
            code = ord(char)
            out.append(f"\\u{code:04x}" if code <= 0xFFFF else f"\\U{code:08x}")
    return '"' + "".join(out) + '"'


_BARE_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# words YAML 1.1 reads as booleans or null, even as keys
_YAML_WORDS = {"y", "n", "yes", "no", "on", "off", "true", "false", "null"}


def _key(name: str) -> str:
    bare = _BARE_KEY.match(name) and name.lower() not in _YAML_WORDS
    return name if bare else _quoted(name)


def _document(
    model: str, values: Mapping[str, float], units: Mapping[str, str], note: str | None, layout: str
) -> str:
    lines = [HEADER]
    if layout == "toml":
        lines.append(f"model = {_quoted(model)}")
        if note is not None:
            lines.append(f"note = {_quoted(note)}")
        lines += ["", "[parameters]"]
        lines += [
            f"{_key(name)} = {{value = {_number(value)}, unit = {_quoted(units[name])}}}"
            for name, value in values.items()
        ]
    else:
        lines.append(f"model: {_quoted(model)}")
        if note is not None:
            lines.append(f"note: {_quoted(note)}")
        lines.append("parameters:")
        lines += [
            f"  {_key(name)}: {{value: {_number(value)}, unit: {_quoted(units[name])}}}"
            for name, value in values.items()
        ]
    return "\n".join(lines) + "\n"


def save_parameters(
    path: str | os.PathLike[str],
    params: Mapping[str, Any],
    model: str,
    *,
    note: str | None = None,
) -> Path:
    """Write ``params`` in the project's layout, YAML or TOML by the suffix of ``path``.

    The values are written with ``repr``, so :func:`load_parameters` reads them back bit for bit;
    each with the model's unit. The file is replaced whole (written to a temporary file beside it,
    then renamed): it is never seen half written.

    Parameters
    ----------
    path
        ``.yaml``, ``.yml`` or ``.toml``.
    params
        Every parameter of ``model``, name -> value (e.g. what :func:`load_parameters` returns, or
        ``PendulumParams.as_dict()``), each checked by the model's rules.
    model
        One of :func:`pendulum.mechanisms`.
    note
        Where the values came from (say, the identification run), written as the ``note`` field.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValueError
        An unknown model, a missing or unknown parameter, a value that breaks its rule, a note that
        is not a string, an unsupported suffix.
    OSError
        The file cannot be written.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"path must be a str or os.PathLike, got {shown(path)}")
    _check_model("model", model)
    target = Path(path)
    layout = _file_layout(target)
    if not isinstance(params, Mapping):
        raise ValueError(f"params must be a mapping of parameter names to values, got {shown(params)}")
    if note is not None and not isinstance(note, str):
        raise ValueError(f"note must be a string or None, got {shown(note)}")
    if note is not None and any(0xD800 <= ord(char) <= 0xDFFF for char in note):
        raise ValueError("note must be text that UTF-8 can encode (it holds a lone surrogate)")
    meta = metadata(model)
    names = [row[0] for row in meta.PARAMETERS]
    unknown = [key for key in params if key not in names]
    if unknown:
        raise ValueError(f"params: {model} has no parameters {shown(unknown)}; it has {', '.join(names)}")
    missing = [name for name in names if name not in params]
    if missing:
        raise ValueError(
            f"params: missing {', '.join(missing)} of {model}: a saved file holds every parameter"
        )
    values = {name: _checked("params", name, params[name], rule) for name, _, _, rule, _ in meta.PARAMETERS}
    units = {row[0]: row[1] for row in meta.PARAMETERS}
    write_text(target, _document(model, values, units, note, layout))
    return target
