"""A model's sizes and the C driver's columns, read from its generated metadata (simulate.h)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from pendulum._generated import DEFAULT_MODEL
from pendulum.core.backends import metadata, native


@dataclass(frozen=True)
class Layout:
    """A model's sizes and the driver's columns, from its generated metadata (simulate.h)."""

    model: str
    dof: int  # coordinates NQ; the state has 2 NQ entries
    inputs: int
    parameters: int
    state_names: tuple[str, ...]
    record_columns: tuple[str, ...]  # x, u, x_ref, a_ref
    summary_columns: tuple[str, ...]

    @property
    def width(self) -> dict[str, int]:
        """Row widths of the driver's per-trajectory inputs."""
        return {"x0": 2 * self.dof, "p": self.parameters, "K": 2 * self.dof, "ref": 4 * self.dof}


@cache
def layout(model: str = DEFAULT_MODEL) -> Layout:
    meta = metadata(model)
    slots = meta.SLOTS
    x = tuple(slots["x"])
    return Layout(
        model=model,
        dof=int(meta.DOF),
        inputs=len(slots["u"]),
        parameters=len(slots["p"]),
        state_names=x,
        # a model without computed torque (underactuated) has no reference slots: its records name
        # the state feedback's reference (simulate_general.h) as the others' are named
        record_columns=(
            *x,
            *slots["u"],
            *slots.get("x_ref", tuple(f"{name}_d" for name in x)),
            *slots.get("a_ref", tuple(f"dd{name}_d" for name in x[: int(meta.DOF)])),
        ),
        summary_columns=(
            *(f"{name}_final" for name in x),
            "rms_error",
            "max_abs_error_after",
            "max_abs_torque",
            "diverged",
            "diverged_time",
            "rms_torque",
        ),
    )


RECORD_COLUMNS = layout().record_columns  # the paper's pendulum: theta, dtheta, tau, theta_d, ...
SUMMARY_COLUMNS = layout().summary_columns


@cache
def has_computed_torque(model: str) -> bool:
    """Whether the model's driver has the computed-torque loop (a motor at every joint)."""
    return bool(native(model)[1].sim_has_computed_torque())
