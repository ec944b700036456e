"""Sinusoid.sample evaluates the generated sinusoid: it once called get_backend without its model."""

import math

import numpy as np

import pendulum


def test_sinusoid_sample_is_the_closed_form():
    ref = pendulum.Sinusoid(amplitude=0.1, angular_frequency=math.pi / 2, phase=0.3, offset=0.05)
    t = np.linspace(0.0, 4.0, 9)
    q, dq, ddq = ref.sample(t)
    w = math.pi / 2
    np.testing.assert_allclose(q, 0.05 + 0.1 * np.cos(w * t + 0.3), rtol=0, atol=1e-15)
    np.testing.assert_allclose(dq, -0.1 * w * np.sin(w * t + 0.3), rtol=0, atol=1e-15)
    np.testing.assert_allclose(ddq, -0.1 * w * w * np.cos(w * t + 0.3), rtol=0, atol=1e-15)
