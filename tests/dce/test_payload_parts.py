"""The closed-form per-kg parts of a point-mass payload (pipeline.dce.payload._point_mass_parts)
against the general path: a second dynamics evaluation of the 1 kg payload model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.dce import dynamics as dyn
from pipeline.dce import payload as pl
from pipeline.dce.capability import evaluate
from pipeline.dce.velocity import coriolis_forms
from pipeline.model.actuators import Actuator, ActuatorSet
from pipeline.model.levels import PayloadGeometry


def test_point_mass_parts_equal_the_unit_model(puma):
    rng = np.random.default_rng(11)
    q = puma.lower + (puma.upper - puma.lower) * rng.random((64, puma.n))
    geom = PayloadGeometry()
    cap = evaluate(puma, q)
    fast = pl._point_mass_parts(puma, cap.dynamics, cap.dce, geom, True)
    assert fast is not None
    zero = ActuatorSet("zero", tuple(Actuator(f"z{i}", 1.0, 1.0, 0.0, 0.0) for i in range(puma.n)))
    d1 = dyn.compute(replace(puma, model=pl.unit_model(puma, geom)), q, zero, velocity=True)
    G_inv_T = np.linalg.inv(puma.transmission).T
    np.testing.assert_allclose(fast.mass_matrix1, d1.mass_matrix, atol=1e-12)
    np.testing.assert_allclose(fast.gravity1, d1.gravity, atol=1e-12)
    np.testing.assert_allclose(fast.E1, G_inv_T @ d1.mass_matrix @ cap.dce.J_inv, rtol=1e-9, atol=1e-9)
    H1 = coriolis_forms(
        d1.christoffel, cap.dynamics.jacobian_derivative, d1.mass_matrix, cap.dce.J_inv, puma.transmission
    )
    scale = np.abs(cap.H).max(axis=(1, 2, 3), keepdims=True)
    assert np.all(np.abs(H1) <= 1e-9 * scale) and not fast.H1.any()
    # other geometries take the general path
    assert pl._point_mass_parts(puma, cap.dynamics, cap.dce, PayloadGeometry(com=(0.0, 0.0, 0.1)), True) is None
