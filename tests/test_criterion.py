"""The criterion P_K of thesis (3.32): exact integrals on known signals, and every error path."""

import numpy as np
import pytest

from drake_pio.design.criterion import CriterionPoint, performance_criterion
from drake_pio.errors import DimensionError


def test_constant_and_sine_integrals_are_exact_enough():
    t = np.linspace(0.0, 10.0, 20001)
    u = np.stack([2.0 * np.ones_like(t), np.sin(t)], axis=1)      # ∫(4 + sin²) = 40 + 5 - sin(20)/4
    e = 0.5 * np.exp(-t)                                           # ∫ 0.25 e^{-2t} = (1 - e^{-20}) / 8
    p = performance_criterion(t, u, e, T=10.0)
    assert isinstance(p, CriterionPoint)
    assert p.input_energy == pytest.approx(45.0 - np.sin(20.0) / 4, rel=1e-7)
    assert p.error_energy == pytest.approx((1 - np.exp(-20.0)) / 8, rel=1e-6)
    assert p.window == 10.0
    np.testing.assert_array_equal(p.as_array(), [p.input_energy, p.error_energy])


def test_window_cuts_the_record_and_interpolates_at_T():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    u = np.ones(4)
    e = np.array([0.0, 1.0, 1.0, 1.0])
    p = performance_criterion(t, u, e, T=1.5)
    assert p.input_energy == pytest.approx(1.5)
    assert p.error_energy == pytest.approx(0.5 + 0.5)        # ramp 0..1 gives 1/2, then 0.5 of 1
    assert performance_criterion(t, u, e).window == 3.0       # default: the whole record


def test_repeated_final_sample_adds_nothing():
    t = np.array([0.0, 1.0, 2.0, 2.0])                         # Drake logs t=T twice after ForcedPublish
    p = performance_criterion(t, np.ones(4), np.zeros(4), T=2.0)
    assert p.input_energy == pytest.approx(2.0)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(t=[0.0], u=[1.0], e=[1.0]), DimensionError, "at least 2 samples"),
    (dict(t=[[0.0, 1.0]], u=[1.0, 1.0], e=[1.0, 1.0]), DimensionError, "1-D vector of sample times"),
    (dict(t=[0.0, 2.0, 1.0], u=[1, 1, 1], e=[1, 1, 1]), ValueError, r"non-decreasing; t\[2\] = 1"),
    (dict(t=[0.0, np.nan], u=[1, 1], e=[1, 1]), ValueError, "t must be finite; entry 1"),
    (dict(t=[0.0, 1.0], u=[1, np.inf], e=[1, 1]), ValueError, "u must be finite; entry"),
    (dict(t=[0.0, 1.0], u=[1, 1, 1], e=[1, 1]), DimensionError, "u must have 2 rows"),
    (dict(t=[0.0, 1.0, 2.0], u=np.ones((2, 3)), e=[1, 1, 1]), DimensionError, "transpose"),
    (dict(t=[0.0, 1.0], u=[1, 1], e=np.ones((2, 2, 2))), DimensionError, "e must be 1-D"),
    (dict(t=[0.5, 1.0], u=[1, 1], e=[1, 1]), ValueError, "must start at 0"),
    (dict(t=[0.0, 1.0], u=[1, 1], e=[1, 1], T=10.0), ValueError, "cover the window T = 10"),
    (dict(t=[0.0, 1.0], u=[1, 1], e=[1, 1], T=0.0), ValueError, r"T must be in \(0"),
    (dict(t=[0.0, 1.0], u=[1, 1], e=[1, 1], T="10"), TypeError, "T must be a real number"),
    (dict(t=[0.0, 1.0], u=["a", "b"], e=[1, 1]), TypeError, "u must be a real array"),
])
def test_bad_inputs_raise_clear_errors(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        performance_criterion(**kwargs)
