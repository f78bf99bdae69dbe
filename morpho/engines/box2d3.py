"""Box2D 3.1 (PyPI `pyb2d3`, pinned in pyproject) engine. The only module that imports pyb2d3.

Mapping of the model onto Box2D 3.1 (derivations and measurements in docs/engines.md):
- each mass is a dynamic body (a static one if fixed) at its position with fixed rotation and
  one circle shape of the mass's contact radius; density = m / (pi r^2) so that the body's
  mass is m (in float32);
- each spring or muscle is a b2DistanceJoint anchored at the two body centres with the spring
  enabled and the length limit off, hertz f = sqrt(k / m_eff) / (2 pi), m_eff = 1 / (1/m_a +
  1/m_b) (1/m = 0 for a fixed mass), and the damping ratio that makes the soft step's
  one-substep determinant the exact flow's e^(-2 zeta omega h) (`soft_damping_ratio`): it
  removes the soft step's numerical damping of about omega h (h = dt / substeps), so it may
  be negative, down to what the scene's fastest mode tolerates; beyond that the damping cannot
  be represented (NumericalDampingWarning). k = 0 creates no joint at all; a k > 0 whose hertz
  rounds to 0 in float32 gets hertz 0 with the spring enabled, which 3.1 reads as "no spring
  force" (with the spring disabled the joint would be a rigid rod);
- a driven muscle keeps the joint length L_min = L0 (1 - R A), its shortest rest length, and
  its motor (speed +MOTOR_SPEED, so that it always pushes at its force limit) adds the force
  k (L(t) - L_min) >= 0 along the joint: the same force as a rest length L(t), set through
  `max_motor_force` every step (setting the length instead zeroes the joint's warm-start
  impulse every step, which measurably loosens the coupled joints: docs/engines.md);
- viscous drag c [N s/m] becomes linear_damping (e^(h c / m) - 1) / h, so that 3.1's
  per-substep factor 1 / (1 + h linear_damping) is the exact decay e^(-h c / m);
- masses collide with the floor only (collision filter), never with another robot of the batch
  (a batch shares one world and one floor); sleeping is off (world and bodies);
- the floor is the model's rigid contact in the limit: Box2D 3.1's soft contact is given the
  stiffest tuning Box2D accepts, contact hertz = CONTACT_HERTZ_SHARE x the substep rate (a
  contact with the static floor is solved at twice that: a quarter of the substep rate), so
  that its stiffness grows as 1 / h^2 and the contact converges to the rigid one as h -> 0.
  Box2D's default, a fixed 30 Hz (60 Hz against the floor), is a soft floor whatever the step:
  it moved converged fitnesses by 0.06 (docs/engines.md, "The floor: rigid in the limit");
- `Box2D3Numerics.substeps` is the number of substeps per step, the engine's accuracy knob (the
  solver iteration counts of Box2D 2.3 do not exist in 3.1).
Positions and velocities are read for all bodies in one call through the batch body API
(`pyb2d3.Bodies`) and returned as float64 (Box2D computes in float32).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from importlib import metadata
from typing import Any

import numpy as np
import pyb2d3 as b2d

from ..scene import Scene, check_batch
from .base import BatchWorld
from .numerics import Box2D3Numerics, Numerics, fastest_mode, warn_numerical_damping

__all__ = [
    "CONTACT_HERTZ_SHARE",
    "ENGINE",
    "MOTOR_SPEED",
    "Box2D3World",
    "compensable_share",
    "contact_hertz",
    "soft_damping_ratio",
]

#: Motor target speed [m/s] of a driven muscle: far beyond any joint speed, so that the motor
#: always acts at its force limit (its force is the muscle's k (L(t) - L_min)).
MOTOR_SPEED = 1.0e6
#: Safety factor on the fastest mode's omega h when bounding the compensation.
MODE_MARGIN = 1.5
#: Contact hertz as a share of the substep rate 1/h: Box2D 3.1 caps it there
#: (`b2World_Step`, world.c: min(contactHertz, 0.125 / h)) and solves a contact with a static body
#: at twice it. A step-proportional stiffness makes the floor rigid in the limit h -> 0.
CONTACT_HERTZ_SHARE = 0.125
#: Box2D 3.1's own contact damping ratio and push-out speed [m/s] (b2DefaultWorldDef), kept:
#: measured at the stiff tuning, neither moves the fitness of the two floor cases that are the
#: soft floor by more than 0.001 (docs/engines.md, "The floor: rigid in the limit").
CONTACT_DAMPING_RATIO = 10.0
CONTACT_PUSH_SPEED = 3.0


def compensable_share(omega_h: float) -> float:
    """The share alpha (<= 1) of the soft step's numerical damping that may be removed when the
    scene's fastest mode has omega h_sub = `omega_h` (docs/engines.md): with the damping lowered
    by 2 alpha h k the step of an undamped mode x = omega h has D = 1 + (1 - 2 alpha) x^2 and is
    stable while D > D_min(x) = (x^2 - 2 + sqrt((2 - x^2)^2 + 16 x^2)) / 4, and its
    determinant keeps its sign while 1 - 2 alpha x^2 >= 0; evaluated at MODE_MARGIN times the
    fastest mode."""
    x = MODE_MARGIN * omega_h
    if x == 0.0:
        return 1.0
    d_min = (x * x - 2.0 + math.sqrt((2.0 - x * x) ** 2 + 16.0 * x * x)) / 4.0
    return max(0.0, min(1.0, 0.5 * (1.0 + (1.0 - d_min) / (x * x)), 0.5 / (x * x)))


def soft_damping_ratio(
    zeta: float, omega: float, h: float, alpha: float = 1.0
) -> tuple[float, float]:
    """(the damping ratio to give Box2D 3.1, the damping ratio the joint then represents) for a
    joint of damping ratio `zeta` and angular frequency `omega` [rad/s] at substep `h` [s],
    removing at most the share `alpha` of the numerical damping (`compensable_share`).

    One substep of 3.1's soft joint (solve, integrate positions, relax) maps (C, C') with
    determinant (1 + s) / (1 + s + x^2)^2, x = omega h, s = 2 zeta_b x (docs/engines.md); the
    exact flow's is E = e^(-2 zeta x). With u = 1 + s the match is E u^2 + (2 E x^2 - 1) u +
    E x^4 = 0, whose larger root u = (1 - 2 E x^2 + sqrt(1 - 4 E x^2)) / (2 E) keeps the
    determinant decreasing in s. With alpha < 1, zeta_b is bounded below by zeta - alpha x (the
    fastest mode's stability); Box2D divides by 2 zeta_b + x, which must not be 0.
    """
    x = omega * h
    if x == 0.0:
        return zeta, zeta
    e = math.exp(-2.0 * zeta * x)
    disc = 1.0 - 4.0 * e * x * x
    exact = (
        ((1.0 - 2.0 * e * x * x + math.sqrt(disc)) / (2.0 * e) - 1.0) / (2.0 * x)
        if disc >= 0
        else -math.inf
    )
    zeta_b = exact if alpha >= 1.0 else max(exact, zeta - alpha * x)
    if abs(2.0 * zeta_b + x) < 1e-6:
        zeta_b = 1e-6 - 0.5 * x
    s = 2.0 * zeta_b * x
    det = (1.0 + s) / (1.0 + s + x * x) ** 2
    represented = -math.log(det) / (2.0 * x) if det > 0 else math.inf
    return zeta_b, represented


def contact_hertz(h: float) -> float:
    """The contact hertz [1/s] morpho gives Box2D 3.1 at substep `h` [s]: CONTACT_HERTZ_SHARE / h
    (against the static floor Box2D solves at twice it, omega h = pi / 2)."""
    return CONTACT_HERTZ_SHARE / h


_FLOOR_CATEGORY = 0x0001
_MASS_CATEGORY = 0x0002


def _filter(category: int, mask: int) -> b2d.Filter:
    f = b2d.Filter()
    f.category_bits = category
    f.mask_bits = mask
    return f


def _shape_def(scene: Scene, category: int, mask: int, density: float) -> b2d.ShapeDef:
    shape_def = b2d.shape_def(density=density)
    shape_def.material = b2d.surface_material(
        friction=scene.friction, restitution=scene.restitution
    )
    shape_def.filter = _filter(category, mask)
    return shape_def


class Box2D3World(BatchWorld):
    """A batch of scenes built into one Box2D 3.1 world (`base.World`).

    `world`, `bodies` (one per mass, robot after robot) and `joints` (one per edge, robot after
    robot; none when k = 0) are exposed for tests that read the engine's state back.
    """

    def __init__(
        self, scenes: Sequence[Scene], numerics: Numerics, velocities: np.ndarray | None = None
    ):
        velocities = check_batch(scenes, velocities)
        numerics = Box2D3Numerics.adopt(numerics)
        first = scenes[0]
        world = b2d.World(gravity=tuple(float(g) for g in first.gravity))
        world.sleeping_enabled = False
        h = numerics.dt / numerics.substeps
        world.set_contact_tuning(contact_hertz(h), CONTACT_DAMPING_RATIO, CONTACT_PUSH_SPEED)
        if first.floor:
            f = first.field
            margin = 1.0 + f.x_max - f.x_min
            ground = world.create_body_from_def(b2d.body_def(type=b2d.BodyType.STATIC))
            ground.create_segment_shape(
                _shape_def(first, _FLOOR_CATEGORY, _MASS_CATEGORY, density=0.0),
                b2d.segment((f.x_min - margin, 0.0), (f.x_max + margin, 0.0)),
            )
        self.world = world
        self._step_call, self._step_args = world.step, (numerics.dt, numerics.substeps)
        self._h = h
        self._batch = b2d.Bodies()
        self._shortest: list[float] = []  # L_min [m] of each driven muscle, as _driven
        self._stiffness: list[float] = []  # k [N/m] of each driven muscle's robot, as _driven
        self._populate(scenes, velocities)
        self._shortest_row = np.array(self._shortest)
        self._k = np.array(self._stiffness)

    def _set_velocity(self, body: Any, vx: float, vy: float) -> None:
        body.linear_velocity = (vx, vy)

    def _disable(self, body: Any) -> None:
        body.enabled = False  # b2Body_Disable: out of the solver with its joints and contacts

    def _add(self, scene: Scene) -> None:
        """Create one robot's bodies and joints; masses collide with the floor only."""
        world, h = self.world, self._h
        bodies = []
        for spec in scene.bodies():
            body = world.create_body_from_def(
                b2d.body_def(
                    type=b2d.BodyType.STATIC if spec.fixed else b2d.BodyType.DYNAMIC,
                    position=(spec.x, spec.y),
                    fixed_rotation=True,
                    linear_damping=math.expm1(h * spec.drag_rate) / h,
                    enable_sleep=False,
                )
            )
            body.create_circle_shape(
                _shape_def(scene, _MASS_CATEGORY, _FLOOR_CATEGORY, spec.density),
                b2d.circle(radius=spec.radius),
            )
            bodies.append(body)
            self._batch.append(body.id)
        k = scene.stiffness
        joints: list[Any] = []
        driven = set((scene.n_springs + scene.active).tolist())
        shortest = scene.rest_lengths.copy()
        if len(scene.active):
            muscles = scene.n_springs + scene.active
            shortest[muscles] *= 1.0 - scene.muscle_R[scene.active] * scene.A
        alpha = compensable_share(fastest_mode(scene) * h)
        poor = []  # (asked, represented) damping ratios of joints 3.1 cannot represent
        # k = 0: no joints at all (nothing to solve); a k too small for float32 still gets
        # hertz 0 with the spring enabled, which 3.1 reads as no force.
        edges = zip(scene.edges, scene.damping, scene.effective_masses, strict=True)
        for e, ((i, j), c, m_eff) in enumerate(edges) if k > 0 else ():
            omega = math.sqrt(k / m_eff)
            asked = float(c / (2.0 * math.sqrt(k * m_eff)))
            zeta_b, represented = soft_damping_ratio(asked, omega, h, alpha)
            if represented - asked > 0.1 * asked + 1e-3:
                poor.append((asked, represented))
            joints.append(
                world.create_distance_joint(
                    body_a=bodies[i],
                    body_b=bodies[j],
                    local_anchor_a=(0.0, 0.0),
                    local_anchor_b=(0.0, 0.0),
                    length=float(shortest[e]),
                    enable_spring=True,
                    hertz=omega / (2.0 * math.pi),
                    damping_ratio=zeta_b,
                    enable_limit=False,
                    enable_motor=e in driven,
                    motor_speed=MOTOR_SPEED,
                    max_motor_force=float(k * (scene.rest_lengths[e] - shortest[e])),
                    collide_connected=False,
                )
            )
        if poor:
            asked, represented = max(poor, key=lambda p: p[1] - p[0])
            warn_numerical_damping("box2d3", h, asked, represented, len(poor))
        self.bodies += bodies
        self.joints += joints
        if joints:
            self._driven += [joints[scene.n_springs + a] for a in scene.active]
            self._shortest += [float(shortest[scene.n_springs + a]) for a in scene.active]
            self._stiffness += [k] * len(scene.active)

    def _hold(self, handle: Any, length: float) -> None:
        raise NotImplementedError  # set_rest_lengths and advance are this class's own

    def set_rest_lengths(self, lengths: Sequence[float]) -> None:
        forces = np.maximum(self._k * (np.asarray(lengths, float) - self._shortest_row), 0.0)
        for joint, force in zip(self._driven, forces.tolist(), strict=True):
            joint.max_motor_force = force

    def advance(self, n_steps: int, rest_lengths: np.ndarray | None = None) -> None:
        step, args = self._step_call, self._step_args
        if rest_lengths is None or not self._driven:
            for _ in range(n_steps):
                step(*args)
            return
        driven = self._driven
        forces = np.maximum(self._k * (rest_lengths - self._shortest_row), 0.0)
        for row in forces.tolist():
            for joint, force in zip(driven, row, strict=False):  # strict costs 0.4 us/step
                joint.max_motor_force = force
            step(*args)

    def positions(self) -> np.ndarray:
        return self._shaped(self._batch.get_positions().astype(np.float64))

    def velocities(self) -> np.ndarray:
        return self._shaped(self._batch.get_linear_velocities().astype(np.float64))


class _Box2D3:
    name = "box2d3"
    version = metadata.version("pyb2d3")
    order = 1  # soft step: first order in the substep h = dt / substeps

    def knobs(self, dt: float) -> dict[str, Numerics]:
        """Substeps per step, the engine's accuracy knob."""
        return {f"{n} sub": Box2D3Numerics(dt=dt, substeps=n) for n in (1, 2, 4, 8)}

    def build(
        self, scenes: Sequence[Scene], numerics: Numerics, velocities: np.ndarray | None = None
    ) -> Box2D3World:
        return Box2D3World(scenes, numerics, velocities)


ENGINE = _Box2D3()
