"""Box2D 2.3 (PyPI `Box2D`, pybox2d) engine. The only module that imports Box2D 2.3.

Mapping of the model onto Box2D (derivations and measurements in docs/engines.md):
- each mass is a dynamic body (static if fixed) with fixed rotation and one circle fixture of
  the mass's contact radius less `CONTACT_SKIN` (Box2D's edge skin minus its linear slop, so
  that a resting mass's centre sits at its model radius); its density gives it exactly mass m;
- each spring or muscle with k > 0 is a soft b2DistanceJoint anchored at the two body centres
  with frequency f = sqrt(k / m_eff) / (2 pi), m_eff = m_a m_b / (m_a + m_b), and a damping
  ratio c' / (2 sqrt(k m_eff)) where c' removes the numerical damping of Box2D's implicit soft
  step (`soft_joint`): c' may be negative, down to what the scene's fastest mode tolerates;
- k = 0 (and k < MIN_STIFFNESS, 1e-12 N/m) creates no joint at all (Box2D reads frequency 0
  as a rigid rod);
- viscous drag c [N s/m] becomes linearDamping (1 - e^(-h c / m)) / h, so that Box2D's
  per-step factor 1 - h linearDamping is the exact decay e^(-h c / m);
- masses collide with the floor only (collision filter), never with each other or with another
  robot of the batch; sleeping is off. A batch shares one world and one floor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import Box2D
import numpy as np

from ..scene import Scene, check_batch
from .base import BatchWorld
from .numerics import Box2DNumerics, Numerics, fastest_mode, warn_numerical_damping

__all__ = ["CONTACT_SKIN", "ENGINE", "Box2D23World", "compensable_share", "soft_joint"]

_MASS_CATEGORY = 0x0002
_FLOOR_CATEGORY = 0x0001


#: Below this k [N/m] no joint is made: Box2D's float32 soft-joint terms (m omega^2, h^2 k)
#: underflow and a positive k would act as a rigid rod (or give NaN). Such a spring exerts
#: less than 1e-12 N per metre of stretch, so "no force" is what the model means anyway.
MIN_STIFFNESS = 1e-12


#: How far above its radius Box2D 2.3 rests a circle on an edge [m]: the edge's skin
#: (b2_polygonRadius, 0.01 m) less the linear slop the position solver leaves (0.005 m).
CONTACT_SKIN = float(Box2D.b2_polygonRadius - Box2D.b2_linearSlop)
#: Safety factor on the fastest mode's omega h when bounding the compensation.
MODE_MARGIN = 1.5


def compensable_share(omega_h: float) -> float:
    """The share alpha (1/2 .. 1) of the implicit step's numerical damping h k that may be
    removed when the scene's fastest mode has omega h = `omega_h` (docs/engines.md): removing
    alpha h K turns the step of a mode x = omega h into (1 + s + (1 - alpha) x^2) v' = v - x^2 C,
    stable while x^2 (2 alpha - 1) < 4; evaluated at MODE_MARGIN times the fastest mode."""
    x = MODE_MARGIN * omega_h
    return 1.0 if x <= 2.0 else 0.5 * (1.0 + 4.0 / (x * x))


def soft_joint(
    k: float, c: float, m_eff: float, dt: float, alpha: float = 1.0
) -> tuple[dict[str, float], float]:
    """Box2D soft-joint parameters for a spring k [N/m] with axial damping c [N s/m] on its
    effective mass m_eff [kg] at time step dt [s], removing at most the share `alpha` of the
    step's numerical damping (`compensable_share`); and the damping ratio the joint then
    represents (derivation in docs/engines.md).

    Box2D 2.3 steps the joint's mode m x'' + c' x' + k x = 0 by linearly implicit Euler, whose
    one-step determinant is 1 / (1 + h c'/m + h^2 k/m); the exact flow's is e^(-c h/m). k is
    kept (statics stay exact) and c' = m (e^(c h/m) - 1)/h - h k makes the two equal; c' is
    bounded below by c - alpha h k (the fastest mode's stability) and by -(1 - 1e-3) h k (Box2D
    reads c' + h k = 0 as a rigid rod).
    """
    h = dt
    exact = m_eff * math.expm1(c * h / m_eff) / h - h * k
    c_box = max(exact, c - alpha * h * k, -(1.0 - 1e-3) * h * k)
    represented = math.log1p(h * (c_box + h * k) / m_eff) / (2.0 * h * math.sqrt(k / m_eff))
    return {
        "frequencyHz": math.sqrt(k / m_eff) / (2.0 * math.pi),
        "dampingRatio": c_box / (2.0 * math.sqrt(k * m_eff)),
    }, represented


class Box2D23World(BatchWorld):
    """A batch of scenes built into one `b2World` (`base.World`). `world`, `bodies` (one per mass,
    robot after robot) and `joints` (one per edge with k > 0, robot after robot) are exposed for
    tests that read the engine's state back."""

    def __init__(
        self, scenes: Sequence[Scene], numerics: Numerics, velocities: np.ndarray | None = None
    ):
        velocities = check_batch(scenes, velocities)
        numerics = Box2DNumerics.adopt(numerics)
        self._dt = numerics.dt
        first = scenes[0]
        world = Box2D.b2World(gravity=tuple(first.gravity))
        world.SetAllowSleeping(False)
        if first.floor:
            f = first.field
            margin = 1.0 + f.x_max - f.x_min
            world.CreateStaticBody().CreateEdgeFixture(
                vertices=[(f.x_min - margin, 0.0), (f.x_max + margin, 0.0)],
                friction=first.friction,
                restitution=first.restitution,
                categoryBits=_FLOOR_CATEGORY,
                maskBits=_MASS_CATEGORY,
            )
        self.world = world
        self._step_call = world.Step
        self._step_args = (numerics.dt, numerics.velocity_iterations, numerics.position_iterations)
        self._populate(scenes, velocities)

    def _set_velocity(self, body: Any, vx: float, vy: float) -> None:
        body.linearVelocity = (vx, vy)

    def _disable(self, body: Any) -> None:
        body.active = False  # b2Body::SetActive(false): out of the world's step

    def _add(self, scene: Scene) -> None:
        """Create one robot's bodies and joints; masses collide with the floor only."""
        world = self.world
        bodies = []
        h = self._dt
        for spec in scene.bodies():
            make = world.CreateStaticBody if spec.fixed else world.CreateDynamicBody
            body = make(
                position=(spec.x, spec.y),
                fixedRotation=True,
                linearDamping=-math.expm1(-h * spec.drag_rate) / h,
                allowSleep=False,
            )
            radius = max(spec.radius - CONTACT_SKIN, 0.5 * spec.radius)
            body.CreateCircleFixture(
                radius=radius,
                density=spec.mass / (math.pi * radius * radius),
                friction=scene.friction,
                restitution=scene.restitution,
                categoryBits=_MASS_CATEGORY,
                maskBits=_FLOOR_CATEGORY,
            )
            bodies.append(body)
        joints = []
        if scene.stiffness >= MIN_STIFFNESS:
            alpha = compensable_share(fastest_mode(scene) * h)
            poor = []  # (asked, represented) damping ratios of joints Box2D cannot represent
            for (i, j), L0, c, m_eff in zip(
                scene.edges, scene.rest_lengths, scene.damping, scene.effective_masses, strict=True
            ):
                params, represented = soft_joint(scene.stiffness, float(c), float(m_eff), h, alpha)
                asked = float(c) / (2.0 * math.sqrt(scene.stiffness * float(m_eff)))
                if represented - asked > 0.1 * asked + 1e-3:
                    poor.append((asked, represented))
                joint = world.CreateDistanceJoint(
                    bodyA=bodies[i],
                    bodyB=bodies[j],
                    localAnchorA=(0.0, 0.0),
                    localAnchorB=(0.0, 0.0),
                    length=float(L0),
                    **params,
                    collideConnected=False,
                )
                joints.append(joint)
            if poor:
                asked, represented = max(poor, key=lambda p: p[1] - p[0])
                warn_numerical_damping("box2d", h, asked, represented, len(poor))
        self.bodies += bodies
        self.joints += joints
        self._driven += [joints[scene.n_springs + a] for a in scene.active] if joints else []

    def positions(self) -> np.ndarray:
        return self._shaped(np.array([(p.x, p.y) for p in [b.position for b in self.bodies]]))

    def velocities(self) -> np.ndarray:
        return self._shaped(np.array([(v.x, v.y) for v in [b.linearVelocity for b in self.bodies]]))


class _Box2D23:
    name = "box2d"
    version = Box2D.__version__
    order = 1  # semi-implicit Euler with implicit soft joints

    def knobs(self, dt: float) -> dict[str, Numerics]:
        """Velocity/position iterations (no effect on accuracy: 8/3 and 4/2 agree to 3 digits)."""
        return {
            "8/3": Box2DNumerics(dt=dt, velocity_iterations=8, position_iterations=3),
            "4/2": Box2DNumerics(dt=dt, velocity_iterations=4, position_iterations=2),
        }

    def build(
        self, scenes: Sequence[Scene], numerics: Numerics, velocities: np.ndarray | None = None
    ) -> Box2D23World:
        return Box2D23World(scenes, numerics, velocities)


ENGINE = _Box2D23()
