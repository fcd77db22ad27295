"""Inertia tensors: which ones the chain's dynamics depend on, what is wrong with one, and the
opt-in repair (issue 34).

**Validity.** A rigid body's inertia about its centre of mass is I = tr(Σ) 𝟙 − Σ, with Σ = ∫ r rᵀ dm
the second moment of mass, so Σ = ½ tr(I) 𝟙 − I. A tensor is physical exactly when Σ ⪰ 0: that is
I ⪰ 0 together with the triangle inequalities I_a + I_b >= I_c of its principal moments
(Σ's eigenvalues are ½(I_a + I_b − I_c) and its permutations). :func:`inertia_defect` names a
violation beyond :data:`INERTIA_RTOL` of the trace.

**What matters** (:func:`judge_defects`). A link's rotational inertia enters the joint-space mass
matrix and bias forces only through the angular velocity and acceleration of its body: when no
revolute (or continuous) chain joint lies between it and the root, the body only translates (a
head on a prismatic torso) or does not move at all (an antenna fixed to the base), and its
tensor cannot change the chain's dynamics. Such a defect is one note line; any other is one
error line naming the link, the defect and both ways out (a ``--root`` below it, or the repair).

**Repair** (:func:`repaired_inertia`): Σ's eigenvalues are clipped at 0 keeping its eigenvectors
(the principal axes), and I' = tr(Σ') 𝟙 − Σ'. A valid tensor is never passed through it (it is
left bit for bit). PR2's principal moments (1, 1, 10)·10⁻³ kg·m² give Σ = (5, 5, −4)·10⁻³,
clipped to (5, 5, 0)·10⁻³, so I' = (5, 5, 10)·10⁻³.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline.errors import RobotSpecError

if TYPE_CHECKING:
    from pipeline.model.urdf_load import UrdfInfo

#: Relative tolerance (of the inertia trace) of the positive semi-definite and triangle checks
#: (URDFs print inertias to a few digits).
INERTIA_RTOL = 1e-6
#: Absolute floor of that tolerance [kg·m²]: round-off of a zero tensor (iCub's head: principal
#: moments ±2.4e-35), far below any real link (1 g at 1 mm is 1e-9).
INERTIA_ATOL = 1e-15


def _moments(e: np.ndarray) -> str:
    return ", ".join(f"{v:.6g}" for v in e)


def inertia_defect(inertia: np.ndarray) -> str | None:
    """What makes the tensor (3, 3) [kg·m²] unphysical (module docstring), None if it is valid."""
    tol = INERTIA_RTOL * max(float(np.trace(inertia)), 0.0) + INERTIA_ATOL
    if not np.allclose(inertia, inertia.T, rtol=0, atol=tol):
        return "expected a symmetric tensor"
    eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if eig[0] < -tol:
        return f"expected a positive semi-definite tensor (kg*m^2), its principal moments are {_moments(eig)}"
    if eig[0] + eig[1] < eig[2] - tol:
        return f"expected principal moments with I1 + I2 >= I3 (triangle inequality), got {_moments(eig)} kg*m^2"
    return None


def repaired_inertia(inertia: np.ndarray) -> np.ndarray:
    """The nearest physical tensor by the module's rule: Σ = ½ tr(I) 𝟙 − I, its eigenvalues
    clipped at 0 on the same eigenvectors, I' = tr(Σ') 𝟙 − Σ'. (3, 3) kg·m² in, (3, 3) out."""
    sym = 0.5 * (inertia + inertia.T)
    sigma = 0.5 * np.trace(sym) * np.eye(3) - sym
    s, V = np.linalg.eigh(sigma)
    sigma_p = (V * np.maximum(s, 0.0)) @ V.T
    return np.trace(sigma_p) * np.eye(3) - sigma_p


def repair_line(link: str, before: np.ndarray, after: np.ndarray, src: str) -> str:
    """One warning line: the link, the principal moments before and after, the relative change
    ‖I' − I‖_F / ‖I‖_F."""
    rel = float(np.linalg.norm(after - before)) / max(float(np.linalg.norm(before)), 1e-300)
    return (
        f"{src}: link {link}: inertia repaired (robot.repair_inertia): principal moments "
        f"{_moments(np.linalg.eigvalsh(before))} -> {_moments(np.linalg.eigvalsh(after))} kg*m^2, "
        f"relative change {rel:.3g}"
    )


def _movers(info: UrdfInfo, link: str, free: set[str]) -> tuple[str | None, str | None]:
    """(a free revolute joint between ``link`` and the root, a free prismatic one), None where none."""
    rot = lin = None
    j = info.joint_to(link)
    while j is not None:
        if j.name in free:
            if j.kind == "prismatic":
                lin = lin or j.name
            else:
                rot = rot or j.name
        j = info.joint_to(j.parent)
    return rot, lin


def judge_defects(info: UrdfInfo, free: set[str]) -> tuple[str, ...]:
    """Note lines for the inertia defects the chain (joints ``free``) cannot feel; the first one it
    can is one :class:`RobotSpecError` (module docstring)."""
    notes = []
    for link, defect in info.defects.items():
        rot, lin = _movers(info, link, free)
        if rot is not None:
            raise RobotSpecError(
                f"inertia: {defect}; the chain joint {rot} rotates it: start the chain below it (--root) or repair "
                "the tensor (init --repair-inertia, robot.repair_inertia = true)",
                info.source,
                f"link {link}",
            )
        why = f"it only translates with the prismatic joint {lin}" if lin else "no chain joint moves it"
        notes.append(f"{info.source}: link {link}: inertia ignored ({why}, so it cannot change the dynamics): {defect}")
    return tuple(notes)
