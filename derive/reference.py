"""Reference trajectories with exact derivatives, differentiated symbolically (section IV)."""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


@dataclass(frozen=True)
class SinusoidReference:
    """``q_d(t) = offset + amplitude cos(angular_frequency t + phase)`` and its two derivatives."""

    time: sp.Symbol
    parameters: tuple[sp.Symbol, ...]  # amplitude, angular_frequency, phase, offset
    position: sp.Expr
    velocity: sp.Expr
    acceleration: sp.Expr


def sinusoid_reference(suffix: str = "") -> SinusoidReference:
    """The sinusoid family; ``suffix`` names one joint's parameters (``amplitude_2``, ...)."""
    t = sp.Symbol("t", real=True)
    amplitude, phase, offset = sp.symbols(f"amplitude{suffix} phase{suffix} offset{suffix}", real=True)
    angular_frequency = sp.Symbol(f"angular_frequency{suffix}", real=True)
    position = offset + amplitude * sp.cos(angular_frequency * t + phase)
    velocity = sp.diff(position, t)
    return SinusoidReference(
        time=t,
        parameters=(amplitude, angular_frequency, phase, offset),
        position=position,
        velocity=velocity,
        acceleration=sp.diff(velocity, t),
    )
