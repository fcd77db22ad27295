"""Earlier implementations kept as test references for the faster code paths that replaced them.

- :func:`coriolis_forms_matmul`: the Coriolis forms H_j as batched N-first matmuls (the
  implementation before :func:`pipeline.dce.velocity.coriolis_forms` moved to component-major
  einsums).

The 2n-call Pinocchio dynamics (Γ from Coriolis matrices, D from Jacobian time variations) is
still part of the package, as ``pipeline.dce.dynamics.compute(..., engine="pinocchio")``.
"""

from __future__ import annotations

import numpy as np


def coriolis_forms_matmul(gam, dj, A, J_inv, transmission) -> np.ndarray:
    """H (N, n, n, n), H[:, j] = J⁻ᵀ (Σ_k (G⁻ᵀ)_jk B_k) J⁻¹ with B_k = Γ_k − Σ_a (A J⁻¹)_ka D_sym,a."""
    N, n = J_inv.shape[:2]
    G_inv_T = np.linalg.inv(transmission).T
    D_sym = 0.5 * (dj + np.swapaxes(dj, 2, 3))
    B = gam.reshape(N, n, n * n) - (A @ J_inv) @ D_sym.reshape(N, n, n * n)
    Hq = (G_inv_T @ B).reshape(N, n, n, n)
    T = (Hq.reshape(N, n * n, n) @ J_inv).reshape(N, n, n, n)  # [N, j, i, b]
    T = T.transpose(0, 2, 1, 3).reshape(N, n, n * n)  # [N, i, (j, b)]
    H = (np.swapaxes(J_inv, 1, 2) @ T).reshape(N, n, n, n).transpose(0, 2, 1, 3)  # [N, j, a, b]
    return 0.5 * (H + np.swapaxes(H, 2, 3))
