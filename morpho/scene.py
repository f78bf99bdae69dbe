"""An engine-neutral scene: a morphology with its parameters applied, as flat float64 arrays.

Every engine builds its world from a `Scene` and nothing else, so the engines share exactly the
validated model and the oscillator. Rest lengths are the masses' start distances. Each spring
and muscle carries the shared stiffness k and an axial damping coefficient

    c_e = 2 * zeta * sqrt(k * m_eff),   m_eff = 1 / (1/m_a + 1/m_b)  (1/m = 0 for a fixed mass)

so that a damping ratio zeta means the same thing for every edge whatever its masses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .genome import Parameters
from .morphology import Box, Morphology

__all__ = ["Scene", "build_scene"]


@dataclass(frozen=True)
class Scene:
    """Arrays describing one robot in its world (SI units).

    Edges are the springs followed by the muscles: `edges[e] = (i, j)` indexes `positions`.
    `active` lists the muscles (indices into the muscle block, 0-based) whose rest length
    changes with time: R * A != 0, T > 0 and k > 0.
    """

    positions: np.ndarray  # (n, 2) start positions [m]
    masses: np.ndarray  # (n,) [kg]
    fixed: np.ndarray  # (n,) bool: pinned masses (anchors) never move
    radii: np.ndarray  # (n,) contact radii [m]
    edges: np.ndarray  # (e, 2) int mass indices
    rest_lengths: np.ndarray  # (e,) L0 [m]
    stiffness: float  # k [N/m], shared
    damping: np.ndarray  # (e,) axial damping c [N s/m]
    n_springs: int  # edges[:n_springs] are springs, the rest muscles
    muscle_R: np.ndarray  # (n_muscles,)
    muscle_phi: np.ndarray  # (n_muscles,) [rad]
    A: float
    T: float  # [s]
    active: np.ndarray  # (n_active,) int
    gravity: np.ndarray  # (2,) [m/s^2]
    drag: float  # viscous drag c [N s/m] on each mass
    floor: bool
    friction: float
    restitution: float
    field: Box
    goal: Box

    @property
    def n_masses(self) -> int:
        return len(self.masses)

    @property
    def inverse_masses(self) -> np.ndarray:
        """1/m [1/kg], 0 for fixed masses."""
        return np.where(self.fixed, 0.0, 1.0 / self.masses)

    @property
    def effective_masses(self) -> np.ndarray:
        """m_eff = 1 / (1/m_a + 1/m_b) [kg] of every edge (a fixed end contributes 1/m = 0)."""
        return _effective_masses(self.inverse_masses, self.edges)


def _effective_masses(inverse_masses: np.ndarray, edges: np.ndarray) -> np.ndarray:
    return 1.0 / (inverse_masses[edges[:, 0]] + inverse_masses[edges[:, 1]])


def build_scene(morphology: Morphology, params: Parameters | None = None) -> Scene:
    """Compile a morphology (with `params` applied, default: the file's values) into a Scene."""
    if params is None:
        params = Parameters.of(morphology)
    index = morphology.mass_index()
    positions = np.array([m.position for m in morphology.masses], dtype=float)
    masses = np.array([m.mass for m in morphology.masses], dtype=float)
    links = [*morphology.springs, *morphology.muscles]
    edges = np.array([(index[s.a], index[s.b]) for s in links], dtype=np.int64).reshape(-1, 2)
    rest = np.linalg.norm(positions[edges[:, 1]] - positions[edges[:, 0]], axis=1)
    k = max(float(params.k), 0.0)
    fixed = np.array([m.fixed for m in morphology.masses], dtype=bool)
    m_eff = _effective_masses(np.where(fixed, 0.0, 1.0 / masses), edges)
    damping = 2.0 * morphology.damping_ratio * np.sqrt(k * m_eff)
    R = np.clip(np.asarray(params.amplitude, dtype=float), 0.0, 1.0)
    A = float(np.clip(params.A, 0.0, 1.0))
    T = max(float(params.T), 0.0)
    driven = T > 0 and k > 0  # with k = 0 a muscle exerts no force whatever its rest length
    active = np.flatnonzero(R * A != 0.0) if driven else np.array([], dtype=np.int64)
    env = morphology.environment
    return Scene(
        positions=positions,
        masses=masses,
        fixed=fixed,
        radii=np.array([m.radius for m in morphology.masses], dtype=float),
        edges=edges,
        rest_lengths=rest,
        stiffness=k,
        damping=damping,
        n_springs=len(morphology.springs),
        muscle_R=R,
        muscle_phi=np.asarray(params.phase, dtype=float),
        A=A,
        T=T,
        active=active,
        gravity=np.array(env.gravity, dtype=float),
        drag=env.drag,
        floor=env.floor.enabled,
        friction=env.floor.friction,
        restitution=env.floor.restitution,
        field=env.field,
        goal=env.goal,
    )
