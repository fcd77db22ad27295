"""The maths core: the Dynamic Capability Equations, batched over configurations (leading axis N).

Imports numpy and Pinocchio only (no I/O, scheduler or UI library; a test enforces it).

- :mod:`~pipeline.dce.dynamics`    the only Pinocchio layer: A(q), g(q), J(q), Christoffel symbols, J̇
- :mod:`~pipeline.dce.rigid`       its numpy engine: the same quantities for a whole batch at once
- :mod:`~pipeline.dce.linalg`      batch layouts (N-first, component-major), row norms, 1-norms
- :mod:`~pipeline.dce.matrices`    E, 𝔸, 𝔽, 𝔾, 𝕋 (seed 001 eq. 3-4, A.8-A.16)
- :mod:`~pipeline.dce.velocity`    ℂ (Coriolis bounds, A.17-A.22 and the mixed bound), speed-torque curve
- :mod:`~pipeline.dce.curve`       the Dynamic Capability Curve, intercepts, limiting rows (seed 000 eq. 10-11)
- :mod:`~pipeline.dce.efficiency`  the actuation efficiency α (seed 000 §3)
- :mod:`~pipeline.dce.points`      performance-point scales (seed 001 eq. 10-12)
- :mod:`~pipeline.dce.capability`  :func:`evaluate`: one batch, one actuator set, every quantity above
"""
