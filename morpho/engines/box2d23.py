"""Box2D 2.3 (PyPI `Box2D`, pybox2d) engine. The only module that imports Box2D 2.3.

Mapping of the model onto Box2D (derivation in docs/physics.md):
- each mass is a dynamic body (a static one if fixed) at its position with fixed rotation and one circle fixture of the
  mass's contact radius; density = m / (pi r^2) so that the body's mass is exactly m;
- each spring or muscle with k > 0 is a soft b2DistanceJoint anchored at the two body centres
  with frequency f = sqrt(k / m_eff) / (2 pi) and dampingRatio zeta = c / (2 sqrt(k m_eff)),
  m_eff = m_a m_b / (m_a + m_b): Box2D's soft constraint then applies -k (l - L) - c dl/dt;
- k = 0 creates no joint at all (Box2D reads frequency 0 as a rigid rod);
- viscous drag c [N s/m] becomes linearDamping = c / m;
- masses collide with the floor only (collision filter), sleeping is off.
"""

from __future__ import annotations

import math

import Box2D
import numpy as np

from ..scene import Scene
from . import Numerics

__all__ = ["ENGINE", "Box2D23World"]

_MASS_CATEGORY = 0x0002
_FLOOR_CATEGORY = 0x0001


class Box2D23World:
    """A scene built into a `b2World`."""

    def __init__(self, scene: Scene, numerics: Numerics):
        self._dt = numerics.dt
        self._vi = numerics.velocity_iterations
        self._pi = numerics.position_iterations
        world = Box2D.b2World(gravity=tuple(scene.gravity))
        world.SetAllowSleeping(False)
        if scene.floor:
            f = scene.field
            margin = 1.0 + f.x_max - f.x_min
            world.CreateStaticBody().CreateEdgeFixture(
                vertices=[(f.x_min - margin, 0.0), (f.x_max + margin, 0.0)],
                friction=scene.friction,
                restitution=scene.restitution,
                categoryBits=_FLOOR_CATEGORY,
                maskBits=_MASS_CATEGORY,
            )
        bodies = []
        for (x, y), m, r, fixed in zip(
            scene.positions, scene.masses, scene.radii, scene.fixed, strict=True
        ):
            make = world.CreateStaticBody if fixed else world.CreateDynamicBody
            body = make(
                position=(float(x), float(y)),
                fixedRotation=True,
                linearDamping=float(scene.drag / m),
                allowSleep=False,
            )
            body.CreateCircleFixture(
                radius=float(r),
                density=float(m / (math.pi * r * r)),
                friction=scene.friction,
                restitution=scene.restitution,
                categoryBits=_MASS_CATEGORY,
                maskBits=_FLOOR_CATEGORY,
            )
            bodies.append(body)
        joints = []
        if scene.stiffness > 0:
            for (i, j), L0, c, m_eff in zip(
                scene.edges, scene.rest_lengths, scene.damping, scene.effective_masses, strict=True
            ):
                joint = world.CreateDistanceJoint(
                    bodyA=bodies[i],
                    bodyB=bodies[j],
                    localAnchorA=(0.0, 0.0),
                    localAnchorB=(0.0, 0.0),
                    length=float(L0),
                    frequencyHz=math.sqrt(scene.stiffness / m_eff) / (2.0 * math.pi),
                    dampingRatio=float(c / (2.0 * math.sqrt(scene.stiffness * m_eff))),
                    collideConnected=False,
                )
                joints.append(joint)
        self.world = world
        self.bodies = bodies
        self.joints = joints
        self._driven = [joints[scene.n_springs + a] for a in scene.active] if joints else []

    def advance(self, n_steps: int, rest_lengths: list[list[float]] | None = None) -> None:
        step, dt, vi, pi = self.world.Step, self._dt, self._vi, self._pi
        if rest_lengths is None or not self._driven:
            for _ in range(n_steps):
                step(dt, vi, pi)
            return
        driven = self._driven
        for row in rest_lengths:
            for joint, length in zip(driven, row):
                joint.length = length
            step(dt, vi, pi)

    def positions(self) -> np.ndarray:
        return np.array([(p.x, p.y) for p in [b.position for b in self.bodies]])

    def velocities(self) -> np.ndarray:
        return np.array([(v.x, v.y) for v in [b.linearVelocity for b in self.bodies]])


class _Box2D23:
    name = "box2d"
    version = Box2D.__version__

    def build(self, scene: Scene, numerics: Numerics) -> Box2D23World:
        return Box2D23World(scene, numerics)


ENGINE = _Box2D23()
