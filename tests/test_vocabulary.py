"""Issue 8.6: one vocabulary (theta, dtheta, ddtheta_d, ...); the old Python names still work."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pendulum
from pendulum import cli
from pendulum.core._engine import RECORD_COLUMNS
from pendulum.paper import figures
from pendulum.paper import section4 as paper


def test_the_result_columns_are_the_records_names() -> None:
    result = pendulum.simulate(t_final=0.01, dt=1e-3)
    assert list(result.columns())[1:7] == list(RECORD_COLUMNS)


def test_old_names_of_a_simulation_result_are_aliases() -> None:
    result = pendulum.simulate(t_final=0.05, dt=1e-3)
    assert result.omega is result.dtheta
    assert result.omega_d is result.dtheta_d
    assert result.alpha_d is result.ddtheta_d
    assert np.array_equal(result.error_rate, result.dtheta_d - result.dtheta)


def test_old_names_of_the_analysis_are_aliases() -> None:
    for eq in pendulum.equilibria(ks=(-1, 0, 1)):
        assert eq.omega == eq.dtheta == 0
        assert eq.to_dict()["dtheta"] == eq.dtheta
    field = pendulum.phase_portrait(n=5)
    assert field.omega is field.dtheta and field.domega is field.ddtheta
    # the drift's first component is the state's dtheta itself (theta' = dtheta)
    drift = pendulum.model().f(np.stack([field.theta, field.dtheta], axis=-1))
    assert np.array_equal(drift[..., 0], field.dtheta) and np.array_equal(drift[..., 1], field.ddtheta)


def test_omega_range_is_an_alias_of_dtheta_range() -> None:
    old = pendulum.phase_portrait(None, (-1.0, 1.0), n=7, omega_range=(-3.0, 2.0))
    new = pendulum.phase_portrait(None, (-1.0, 1.0), n=7, dtheta_range=(-3.0, 2.0))
    positional = pendulum.phase_portrait(None, (-1.0, 1.0), (-3.0, 2.0), 7)
    for field in (old, positional):
        for name in ("theta", "dtheta", "ddtheta"):
            assert np.array_equal(getattr(field, name), getattr(new, name))
    # an error names the argument given
    with pytest.raises(ValueError, match=r"^omega_range must be \(low, high\) with low < high"):
        pendulum.phase_portrait(omega_range=(1.0, -1.0))


@pytest.mark.parametrize("draw", [pendulum.phase_portrait, figures.phase_portrait_figure])
def test_dtheta_range_and_omega_range_together_are_refused(draw) -> None:
    with pytest.raises(ValueError, match="give dtheta_range or its old name omega_range, not both"):
        draw(dtheta_range=(-1.0, 1.0), omega_range=(-1.0, 1.0))


def test_the_omega_range_option_is_an_alias(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    parser = cli.build_parser()
    old = parser.parse_args(["phase-portrait", "--out", "x.svg", "--omega-range", "-3", "4"])
    new = parser.parse_args(["phase-portrait", "--out", "x.svg", "--dtheta-range", "-3", "4"])
    assert old.dtheta_range == new.dtheta_range == [-3.0, 4.0]
    target = tmp_path / "fig2.svg"
    code = cli.main(["phase-portrait", "--out", str(target), "--omega-range", "-5", "5"])
    assert code == 0 and capsys.readouterr().out == f"wrote {target}\n" and target.stat().st_size > 0


def test_report_json_keeps_its_schema_keys_next_to_the_new_ones() -> None:
    from pendulum.paper.report import _equilibrium_entry, gain_set_entry

    (eq,) = pendulum.equilibria(ks=(1,))
    entry = _equilibrium_entry(eq)
    assert entry["omega"] == entry["dtheta"] == 0.0
    result = pendulum.simulate(t_final=0.05, dt=1e-3)
    row, _ = gain_set_entry(paper.GAIN_SETS[0], result, (0.0, 0.0))
    assert row["omega_final"] == row["dtheta_final"] == result.dtheta[-1]
