"""The paper's layer: the pendulum of the paper under its own names (``PendulumParams``,
``Controller``, ``simulate`` with theta names, all thin over ``Mechanism("pendulum")``), the
section IV scenario and its report, the phase-plane analysis, and the figures and animations.
"""
