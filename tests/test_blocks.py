"""modelgen.blocks: the quadratic saturation through its two defining points, in closed form."""
import casadi as ca
import numpy as np
import pytest

from modelgen.blocks import quadratic_saturation, quadratic_saturation_coefficients


@pytest.mark.parametrize("x1,s1,x2,s2", [(1.0, 0.1, 1.2, 0.4), (1.0, 0.03, 1.2, 0.25), (3.1, 0.33, 4.1, 0.93)])
def test_saturation_passes_through_its_points(x1, s1, x2, s2):
    A, B = quadratic_saturation_coefficients(x1, s1, x2, s2)
    f = ca.Function("S", [sx := ca.SX.sym("x")], [quadratic_saturation(sx, float(A), float(B))])
    assert float(f(x1)) == pytest.approx(s1, rel=1e-12)
    assert float(f(x2)) == pytest.approx(s2, rel=1e-12)
    # closed form: B (x - A)^2 / x above A, nothing below
    x = 0.5 * (A + x1)
    assert float(f(x)) == pytest.approx(float(B) * (x - A) ** 2 / x, rel=1e-12)
    assert float(f(0.9 * float(A))) == 0.0


def test_no_saturation_and_bad_points():
    A, B = quadratic_saturation_coefficients(np.array([1.0, 1.0]), np.array([0.0, 0.1]),
                                             np.array([1.2, 1.2]), np.array([0.0, 0.4]))
    assert A[0] == 0.0 and B[0] == 0.0 and B[1] > 0
    with pytest.raises(ValueError, match="0 < x1 < x2"):
        quadratic_saturation_coefficients(1.2, 0.1, 1.0, 0.4)
    with pytest.raises(ValueError, match="s1 x1 < s2 x2"):
        quadratic_saturation_coefficients(1.0, 0.5, 1.2, 0.1)
