"""pymunk (Chipmunk2D, float64) engine: a benchmark-only peer of the Box2D engines.

Installed with the `bench` extra (`pip install 'morpho[bench]'`); the registry imports this
module when the engine is first used, and pymunk's absence raises `EngineUnavailable` with that
command.

Mapping of the model onto Chipmunk 7 (pymunk 7):
- each mass is a dynamic body of mass m with an infinite moment (no rotation, so a foot slides
  rather than rolls), or a static body if fixed, with one circle shape of the contact radius;
- each spring or muscle with k > 0 is a `DampedSpring` between the body centres with stiffness
  k [N/m] and damping c [N s/m]: Chipmunk applies the spring force -k (l - L) explicitly and
  damps the relative axial velocity by exactly exp(-c h / m_eff) per step, so there is no
  numerical damping (but the explicit spring goes unstable beyond omega h ~ 2); k = 0 creates
  no spring;
- a driven muscle's rest length is set before every step (zero-order hold, like Box2D), through
  Chipmunk's own setter (pymunk's private cffi `lib`: a third of the property's cost);
- the floor is a static segment 1 m thick with its top on y = 0 (a thin one lets fast
  circles tunnel); Chipmunk multiplies the two shapes' friction and
  elasticity, so the floor has 1 and each mass the scene's mu and e (Chipmunk has no restitution
  velocity threshold); collision slop 0.005 m (Box2D 2.3's linear slop) instead of Chipmunk's
  0.1;
- viscous drag c [N s/m] multiplies each velocity by exp(-h c / m) per step (a per-body velocity
  function, installed only when c > 0);
- masses collide with the floor only (shape filter), never with another robot of the batch (a
  batch shares one space and one floor); Chipmunk does not sleep by default;
- `PymunkNumerics.iterations` is Chipmunk's solver iteration count (contacts only: springs
  are force elements).
Positions and velocities are read for all bodies in one call (`pymunk.batch`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from importlib import metadata
from typing import Any

import numpy as np
import pymunk
import pymunk.batch
from pymunk._chipmunk_cffi import lib as chipmunk

from ..scene import Scene, check_batch
from .base import BatchWorld
from .numerics import Numerics, PymunkNumerics

__all__ = ["ENGINE", "PymunkWorld"]

_FLOOR_CATEGORY = 0x0001
_MASS_CATEGORY = 0x0002
#: Allowed floor overlap [m] before Chipmunk pushes a shape out (Box2D's b2_linearSlop).
COLLISION_SLOP = 0.005
#: Half-thickness [m] of the floor segment (its top surface is y = 0).
FLOOR_RADIUS = 0.5


class PymunkWorld(BatchWorld):
    """A batch of scenes built into one `pymunk.Space` (`base.World`). `space`, `bodies` (one per
    mass, robot after robot) and `joints` (one `DampedSpring` per edge when k > 0) are exposed
    for tests."""

    def __init__(
        self, scenes: Sequence[Scene], numerics: Numerics, velocities: np.ndarray | None = None
    ):
        velocities = check_batch(scenes, velocities)
        numerics = PymunkNumerics.adopt(numerics)
        self._dt = numerics.dt
        first = scenes[0]
        space = pymunk.Space()
        space.gravity = (float(first.gravity[0]), float(first.gravity[1]))
        space.iterations = numerics.iterations
        space.collision_slop = COLLISION_SLOP
        floor_filter = pymunk.ShapeFilter(categories=_FLOOR_CATEGORY, mask=_MASS_CATEGORY)
        if first.floor:
            f = first.field
            margin = 1.0 + f.x_max - f.x_min
            # A thick segment whose top is y = 0: a zero-radius one lets a circle whose centre
            # crosses y = 0 within a step tunnel through (measured: dropped from 0.95 m).
            floor = pymunk.Segment(
                space.static_body,
                (f.x_min - margin, -FLOOR_RADIUS),
                (f.x_max + margin, -FLOOR_RADIUS),
                FLOOR_RADIUS,
            )
            floor.friction, floor.elasticity, floor.filter = 1.0, 1.0, floor_filter
            space.add(floor)
        self.space = space
        self._step_call, self._step_args = space.step, (numerics.dt,)
        # Chipmunk's setter, bypassing pymunk's property (0.14 instead of 0.48 us a call).
        self._set_rest_length = chipmunk.cpDampedSpringSetRestLength
        self._populate(scenes, velocities)
        # Batch reads cover the dynamic bodies, in the order they were added.
        fixed = np.concatenate([s.fixed for s in scenes])
        self._moving = np.flatnonzero(~fixed)
        self._start = np.concatenate([s.positions for s in scenes]).astype(np.float64)
        self._buffer = pymunk.batch.Buffer()
        self.n_robots = len(scenes)
        self._shape = (len(scenes), first.n_masses, 2)

    def _hold(self, handle: Any, length: float) -> None:
        self._set_rest_length(handle, length)

    def _set_velocity(self, body: Any, vx: float, vy: float) -> None:
        if body.body_type == pymunk.Body.DYNAMIC:
            body.velocity = (vx, vy)

    def _add(self, scene: Scene) -> None:
        """Create one robot's bodies and springs; masses collide with the floor only."""
        space = self.space
        mass_filter = pymunk.ShapeFilter(categories=_MASS_CATEGORY, mask=_FLOOR_CATEGORY)
        bodies = []
        for spec in scene.bodies():
            if spec.fixed:
                body = pymunk.Body(body_type=pymunk.Body.STATIC)
            else:
                body = pymunk.Body(spec.mass, math.inf)
                if scene.drag > 0:
                    body.velocity_func = _drag(math.exp(-self._dt * scene.drag / spec.mass))
            body.position = (spec.x, spec.y)
            shape = pymunk.Circle(body, spec.radius)
            shape.friction, shape.elasticity = float(scene.friction), float(scene.restitution)
            shape.filter = mass_filter
            space.add(body, shape)
            bodies.append(body)
        springs = []
        if scene.stiffness > 0:
            for (i, j), L0, c in zip(scene.edges, scene.rest_lengths, scene.damping, strict=True):
                spring = pymunk.DampedSpring(
                    bodies[i],
                    bodies[j],
                    (0.0, 0.0),
                    (0.0, 0.0),
                    float(L0),
                    float(scene.stiffness),
                    float(c),
                )
                space.add(spring)
                springs.append(spring)
        self.bodies += bodies
        self.joints += springs
        driven = [springs[scene.n_springs + a] for a in scene.active] if springs else []
        self._driven += [spring._constraint for spring in driven]

    def advance(self, n_steps: int, rest_lengths: np.ndarray | None = None) -> None:
        """`BatchWorld.advance` with Chipmunk's rest-length setter (the springs have no
        settable `length`)."""
        if rest_lengths is None or not self._driven:
            super().advance(n_steps)
            return
        step, dt, hold, driven = self.space.step, self._dt, self._set_rest_length, self._driven
        for row in rest_lengths.tolist():
            for spring, length in zip(driven, row, strict=False):
                hold(spring, length)
            step(dt)

    def _read(self, field) -> np.ndarray:
        self._buffer.clear()
        pymunk.batch.get_space_bodies(self.space, field, self._buffer)
        return np.frombuffer(self._buffer.float_buf(), dtype=np.float64).reshape(-1, 2)

    def positions(self) -> np.ndarray:
        out = self._start.copy()
        out[self._moving] = self._read(pymunk.batch.BodyFields.POSITION)[: len(self._moving)]
        return out.reshape(self._shape)

    def velocities(self) -> np.ndarray:
        out = np.zeros_like(self._start)
        out[self._moving] = self._read(pymunk.batch.BodyFields.VELOCITY)[: len(self._moving)]
        return out.reshape(self._shape)


def _drag(factor: float):
    """A velocity function multiplying v by `factor` each step (exact exponential drag)."""

    def velocity_func(body, gravity, damping, dt) -> None:
        pymunk.Body.update_velocity(body, gravity, damping * factor, dt)

    return velocity_func


class _Pymunk:
    name = "pymunk"
    version = metadata.version("pymunk")
    order = 1  # symplectic Euler (second order only without damping)

    def knobs(self, dt: float) -> dict[str, Numerics]:
        """Chipmunk's iteration count (contacts only; springs are force elements)."""
        return {"10 it": PymunkNumerics(dt=dt, iterations=10)}

    def build(
        self, scenes: Sequence[Scene], numerics: Numerics, velocities: np.ndarray | None = None
    ) -> PymunkWorld:
        return PymunkWorld(scenes, numerics, velocities)


ENGINE = _Pymunk()
