"""Can a design carry itself? Its static equilibrium from the robot model and its actuators,
solved before any design is proposed (and when the lab records one).

Two supports are checked in turn: standing on all legs, and on the first group of the robot's
gait (for Daisy a tripod, the other three legs lifted as high as the gait needs), the support a
walking gait needs at every step. For each, the body is set down stiff (every joint at its
target) on the feet that take it first: the face of their convex hull with the centre of mass
over it. Friction pins those feet where they touch. Then its weight comes on and the chassis
settles where the position loops' torques (kp times target minus angle, plus the feed-forward
efforts the description gives them: robots/feedforward.py), the links' weights and the feet's
ground forces balance: six equations in the chassis's six degrees of
freedom, solved by Newton (a first Jacobian from the legs' stiffness, then Broyden's updates);
each stance leg's angles follow from its pinned foot, its ground force from its torques. On all
legs, a foot that sags onto the ground is pinned where it lands, one the ground would have to
pull lets go, and a body left on fewer than three feet rocks over onto others; where that needs
it, the weight comes on in steps. A design fails when a joint needs more than its controller's
output limit, the legs give way (no equilibrium carries the weight), the body tips, a foot needs
more friction than `FRICTION`, or the chassis sags below the clearance.

Held against the simulation (tests/test_support.py), Daisy on HEBI's kit geometry with its
feed-forward: where PyBullet's body holds the tripod on three feet the loads agree within 0.03
of a joint's limit (0.18 m segments 0.41 here, 0.44 there; 0.25 m 0.57 and 0.59; the stock
0.325 m 0.74 and 0.74); standing on all legs the chassis
settles within 7 mm and 2 degrees of PyBullet's on the stock design and uneven ones. A lifted leg
sags (or reaches down) to its own balance, and on all legs lands where it meets the ground. With
the feed-forward there can be more than one rest: a body set down on four feet whose other two
hang 3-4 cm up stays there, where PyBullet's, dropped from 2 cm, comes down on all six. A check
costs 6-12 ms on a standing design, 50-100 ms on one that fails.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from coadapt_lab.robots.actuators import Actuators
from coadapt_lab.robots.designs import Design
from coadapt_lab.robots.feedforward import STANCE_BAND, StanceFeedForward
from coadapt_lab.robots.gaits import Gait
from coadapt_lab.robots.leg_statics import Legs, LegState, cross
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import matrices_to_quats

GRAVITY = 9.81  # m/s^2
FRICTION = 0.6  # friction coefficient counted on: rubber feet on a lab floor, below the sim's 1.0
TOUCH = 1e-3  # m: a foot this close to the face the stiff body rests on carries it from the start
TOLERANCE = 1e-4  # share of the weight left unbalanced (as force, and as moment over MOMENT_ARM)
MOMENT_ARM = 0.1  # m: moments are balanced as forces at this lever
MAX_ITERATIONS = 12
FINITE_STEP = 1e-6  # m and rad: the differences' step where the stiffness estimate goes stale
LIFTED_SAG_STEPS = 4  # fixed-point steps to a lifted leg's balance, at each pose the solve tries
LOAD_STEPS = (0.25, 0.5, 0.75, 1.0)  # shares of the weight put on in turn where all at once fails


@dataclass(frozen=True)
class SupportCheck:
    stands: bool
    torque_margin: float  # 1 - the highest share of its limit a joint needs (<= 0: cannot hold)
    clearance_m: float  # least gap under the sagged chassis over the supports checked
    reason: str  # why it fails ("" when it stands)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _rotation(vector: np.ndarray) -> np.ndarray:
    """The rotation by a rotation vector (axis times angle), Rodrigues."""
    angle = float(np.linalg.norm(vector))
    if angle < 1e-12:
        return np.eye(3)
    x, y, z = vector / angle
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * skew + (1.0 - np.cos(angle)) * (skew @ skew)


@dataclass(frozen=True)
class _Trial:
    """One chassis pose tried by the solve: its motion `x` from the set-down pose (position in
    the world, turn in its own axes), that pose, the legs there and the stance feet's ground
    forces (chassis frame)."""

    x: np.ndarray
    rotation: np.ndarray
    position: np.ndarray
    state: LegState
    forces: np.ndarray


@dataclass(frozen=True)
class _Rest:
    """The body at rest on pinned feet: world rotation and position of the chassis, the joints'
    torques, the stance feet's ground forces (world), the share of its weight they carry (below
    1 where the legs give way under more), or why there is none."""

    rotation: np.ndarray
    position: np.ndarray
    torques: np.ndarray  # (legs, joints)
    stance: np.ndarray  # the feet on the ground
    forces: np.ndarray  # (stance, 3)
    share: float = 1.0
    failure: str = ""  # "", "tips" or "gives way"


def _set_down(
    feet: np.ndarray, centre: np.ndarray, legs: tuple[int, ...], touch: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """(stance feet, chassis rotation) of the stiff body resting on `legs`' feet (chassis frame):
    the face of their hull with every other foot on or above it and the centre of mass over it,
    the least tilted such face; None if there is none (it tips: fewer than three feet too)."""
    if len(legs) < 3:
        return None
    trios = np.array(list(itertools.combinations(legs, 3)))
    a, b, c = (feet[trios[:, k]] for k in range(3))
    normals = cross(b - a, c - a)
    sizes = np.linalg.norm(normals, axis=1)
    normals = normals / np.maximum(sizes, 1e-12)[:, None] * np.where(normals[:, 2] < 0, -1.0, 1.0)[:, None]
    heights = np.einsum("tlk,tk->tl", feet[list(legs)][None] - a[:, None], normals)  # above each face
    # the centre of mass straight down (along -normal) in the triangle: barycentric weights
    edges = np.stack([b - a, c - a], axis=2)  # (trios, 3, 2)
    across = np.swapaxes(edges, 1, 2)
    weights = np.linalg.solve(across @ edges + 1e-15 * np.eye(2), across @ (centre - a)[..., None])[..., 0]
    rests = (
        (sizes > 1e-9)
        & (heights.min(axis=1) >= -TOUCH)
        & (weights.min(axis=1) >= 0)
        & (weights.sum(axis=1) <= 1)
    )
    if not rests.any():
        return None
    face = int(np.where(rests, normals[:, 2], -np.inf).argmax())
    stance = np.array(legs)[heights[face] <= touch]
    turn = cross(normals[face], np.array([0.0, 0.0, 1.0]))  # the chassis turned so that the face is level
    sine = float(np.linalg.norm(turn))
    rotation = _rotation(turn / sine * np.arcsin(min(sine, 1.0))) if sine > 1e-12 else np.eye(3)
    return stance, rotation


def _rest(
    model: RobotModel, legs: Legs, actuators: Actuators, targets: np.ndarray, group: tuple[int, ...]
) -> _Rest:
    """The equilibrium of the body set down on `group`'s feet with its joints aiming at `targets`
    ((legs, joints)), its weight on (module docstring)."""
    kp = actuators.kp[legs.index]
    stiff = legs.state(targets)
    feedforward = StanceFeedForward.of(model)
    # with the feed-forward every foot it would give a share to is pushed onto the ground
    touch = STANCE_BAND if feedforward is not None else TOUCH
    placed = _set_down(stiff.feet, legs.centre_of_mass(stiff), group, touch)
    if placed is None:
        return _Rest(
            np.eye(3), np.zeros(3), np.zeros_like(targets), np.array(group), np.zeros((0, 3)), failure="tips"
        )
    stance, start = placed
    lift = model.foot_radius - (start @ stiff.feet[stance[0]])[2]
    pinned = stiff.feet @ start.T + [0.0, 0.0, lift]  # every foot's world place as set down,
    pinned[stance, 2] = model.foot_radius  # those down on the ground
    lands = len(group) == len(model.limbs)  # on all legs any foot may carry; in a gait's step, the group's
    return _Balance(legs, kp, targets, start, lift, model.foot_radius, lands, feedforward, touch).on(
        pinned, stance
    )


def _skews(vectors: np.ndarray) -> np.ndarray:
    """(..., 3, 3) cross-product matrices: skews(a) @ b == a x b."""
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    zero = np.zeros_like(x)
    return np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(vectors.shape + (3,))


def _stiffness(legs: Legs, kp: np.ndarray, found: _Trial, stance: np.ndarray, share: float) -> np.ndarray:
    """(6, 6) how the imbalance changes with the chassis's position (world) and turn (its own
    axes), to first order: each pinned foot moves against the chassis by -R^T dt + p x dw, and
    its leg pushes back with its joints' stiffness through its Jacobian; the weight turns with
    the frame. The first guess of the solve; Broyden's updates refine it."""
    rotation, state, forces = found.rotation, found.state, found.forces
    rows = state.jacobians()[stance]  # (stance, joints, 3)
    inverse = np.linalg.inv(rows)  # force per torque
    feet_stiffness = inverse @ (kp[stance][..., None] * np.swapaxes(inverse, 1, 2))  # (stance, 3, 3)
    feet = state.feet[stance]
    moves = np.concatenate(
        [np.broadcast_to(-rotation.T, (len(stance), 3, 3)), _skews(feet)], axis=2
    )  # (stance, 3, 6): the foot's motion in the chassis frame per chassis motion
    pushes = feet_stiffness @ moves
    gravity = rotation.T @ [0.0, 0.0, -GRAVITY * share] * legs.total_mass
    turned = np.zeros((3, 6))
    turned[:, 3:] = _skews(gravity)  # the weight's change in chassis axes as the chassis turns
    force = pushes.sum(axis=0) + turned
    moment = (_skews(feet) @ pushes - _skews(forces) @ moves).sum(axis=0)
    moment += _skews(legs.centre_of_mass(state)) @ turned
    return np.vstack([force, moment / MOMENT_ARM])


class _Balance:
    """Where the chassis comes to rest on pinned feet: the forces and moments on the body
    balanced by Newton with Broyden updates over its position (world) and turn (its own axes)."""

    def __init__(
        self,
        legs: Legs,
        kp: np.ndarray,
        targets: np.ndarray,
        start: np.ndarray,
        lift: float,
        radius: float,
        lands: bool,
        feedforward: StanceFeedForward | None,
        touch: float,
    ):
        self.legs, self.kp, self.targets, self.start, self.lift = legs, kp, targets, start, lift
        self.radius = radius  # the feet's: a foot's centre this high touches the ground
        # whether a lifted foot may come down and carry: not in a gait's step, where the lifted
        # legs are taken as high as the gait needs (how high is the gait's, not the body's, choice)
        self.lands = lands
        self.feedforward = feedforward  # the efforts the loops add (the description's; robots/feedforward.py)
        self.touch = touch  # how close to the ground a set-down foot must be to go down on it

    def on(self, pinned: np.ndarray, stance: np.ndarray) -> _Rest:
        """At rest on the `stance` feet, pinned at `pinned` (world, every foot's; the others' are
        ignored): all the weight at once where no foot changes, else in LOAD_STEPS. A foot the
        ground would have to pull lets go; where the lifted feet may land (`self.lands`), one that
        sinks onto the ground is pinned where it lands, and where the legs would give way the body
        sinks onto its lowest lifted foot; else the first is a failure, and so is the second."""
        self.angles = self.targets.copy()
        found, settled = self._solve(pinned[stance], stance, 1.0, np.zeros(6))
        if settled and not any(self._changes(found, stance)):
            return self._rest(found, stance, 1.0)
        self.angles, x, pinned, last = self.targets.copy(), np.zeros(6), pinned.copy(), None
        for share in LOAD_STEPS:
            for _ in range(2 * len(self.targets)):  # the feet that land or let go at this share
                found, settled = self._solve(pinned[stance], stance, share, x)
                landed, pulling = self._changes(found, stance) if found is not None else ([], [])
                if not settled:  # no balance: its forces say nothing; lifted feet it heads onto land
                    pulling = []
                    if not landed:  # nor any it heads onto: the body sinks onto its lowest lifted foot
                        landed = self._lowest_lifted(last[0], stance) if last else []
                        if not landed or not self.lands:
                            return self._failed(last, stance, "gives way")
                        found = last[0]
                        self.angles = found.state.angles
                if not landed and not pulling:
                    break
                if landed:
                    world = found.state.feet[landed] @ found.rotation.T + found.position
                    pinned[landed] = np.column_stack([world[:, :2], np.full(len(landed), self.radius)])
                    stance = np.array(sorted({*stance.tolist(), *landed}))
                else:
                    stance = stance[stance != pulling[0]]
                    if len(stance) < 3:
                        if not self.lands:
                            return dataclasses.replace(self._rest(found, stance, share), failure="tips")
                        # it rocks over onto other feet: set down again as it is now, sagged
                        placed = self._set_down_again(found.state)
                        if placed is None:
                            return dataclasses.replace(self._rest(found, stance, share), failure="tips")
                        stance, pinned = placed
                        found = dataclasses.replace(found, x=np.zeros(6))
                x = found.x
            x, last = found.x, (found, stance, share)
        return self._rest(found, stance, 1.0)

    def _set_down_again(self, state: LegState) -> tuple[np.ndarray, np.ndarray] | None:
        """(stance, every foot's pinned place) of the body set down afresh in its sagged shape."""
        placed = _set_down(
            state.feet, self.legs.centre_of_mass(state), tuple(range(len(self.targets))), self.touch
        )
        if placed is None:
            return None
        stance, self.start = placed
        self.lift = self.radius - (self.start @ state.feet[stance[0]])[2]
        pinned = state.feet @ self.start.T + [0.0, 0.0, self.lift]
        pinned[stance, 2] = self.radius
        return stance, pinned

    def _failed(self, last: tuple[_Trial, np.ndarray, float] | None, stance: np.ndarray, why: str) -> _Rest:
        """The last balance reached before `why`, marked so."""
        if last is None:
            return _Rest(
                self.start, np.zeros(3), np.zeros_like(self.targets), stance, np.zeros((0, 3)), 0.0, why
            )
        return dataclasses.replace(self._rest(*last), failure=why)

    def _heights(self, found: _Trial) -> np.ndarray:
        """Every foot's centre's height above the ground."""
        return (found.state.feet @ found.rotation.T + found.position)[:, 2]

    def _lowest_lifted(self, found: _Trial, stance: np.ndarray) -> list[int]:
        """The lifted feet (within TOUCH of each other) nearest the ground."""
        lifted = np.setdiff1d(np.arange(len(self.targets)), stance)
        if not len(lifted):
            return []
        heights = self._heights(found)[lifted]
        return [int(k) for k in lifted[heights <= heights.min() + TOUCH]]

    def _changes(self, found: _Trial, stance: np.ndarray) -> tuple[list[int], list[int]]:
        """(lifted feet below the ground, stance feet pulled, the most pulled first) of a balance."""
        heights = self._heights(found)
        lifted = np.setdiff1d(np.arange(len(self.targets)), stance) if self.lands else []
        upward = (found.forces @ found.rotation.T)[:, 2]
        return (
            [int(k) for k in lifted if heights[k] < self.radius - TOUCH],
            [int(stance[k]) for k in np.argsort(upward) if upward[k] <= 0],
        )

    def _rest(self, found: _Trial, stance: np.ndarray, share: float) -> _Rest:
        rotation, state = found.rotation, found.state
        # what every loop applies: a stance leg's carries its share, a lifted leg's its own links
        torques = self._loops(state, rotation.T @ [0.0, 0.0, -GRAVITY * share], self._down(stance))
        return _Rest(rotation, found.position, torques, stance, found.forces @ rotation.T, share)

    def _imbalance(
        self, x: np.ndarray, feet: np.ndarray, stance: np.ndarray, share: float
    ) -> tuple[np.ndarray, _Trial]:
        legs = self.legs
        rotation, position = self.start @ _rotation(x[3:]), np.array([0.0, 0.0, self.lift]) + x[:3]
        state = legs.reach(self.angles, (feet - position) @ rotation, stance)
        self.angles = state.angles
        gravity = rotation.T @ [0.0, 0.0, -GRAVITY * share]
        down = self._down(stance)
        lifted = ~down
        angles = state.angles.copy()
        angles[lifted] = self.targets[lifted]  # from its targets each time: a function of the pose alone
        for _ in range(LIFTED_SAG_STEPS if lifted.any() else 0):
            # a lifted leg sags (or, pushed, reaches down) until its joints balance
            torques = self._loops(state, gravity, down) + legs.gravity_torques(state, gravity)
            angles[lifted] += torques[lifted] / self.kp[lifted]
            state = legs.state(angles)
        torques = self._loops(state, gravity, down) + legs.gravity_torques(state, gravity)
        # each stance leg: motor and weight torques plus the ground's (rows . force) sum to zero
        forces = -np.linalg.solve(state.jacobians()[stance], torques[stance][..., None])[..., 0]
        force = forces.sum(axis=0) + legs.total_mass * gravity
        moment = cross(state.feet[stance], forces).sum(axis=0) + cross(
            legs.centre_of_mass(state), legs.total_mass * gravity
        )
        return np.concatenate([force, moment / MOMENT_ARM]), _Trial(x, rotation, position, state, forces)

    def _down(self, stance: np.ndarray) -> np.ndarray:
        """(legs,) bool: which feet are in `stance` (indices)."""
        down = np.zeros(len(self.targets), dtype=bool)
        down[stance] = True
        return down

    def _loops(self, state: LegState, gravity: np.ndarray, down: np.ndarray) -> np.ndarray:
        """(legs, joints) what the position loops apply: their sag torque, and the feed-forward
        (its share of the weight on the feet `down`: in the rest it solves for, the pinned ones)."""
        torques = self.kp * (self.targets - state.angles)
        if self.feedforward is None:
            return torques
        return torques + self.feedforward.leg_efforts(state, gravity, down)

    def _differences(
        self, x: np.ndarray, residual: np.ndarray, feet: np.ndarray, stance: np.ndarray, share: float
    ) -> np.ndarray:
        """(6, 6) the imbalance's Jacobian by forward differences."""
        angles, jacobian = self.angles, np.empty((6, 6))
        for k in range(6):
            self.angles = angles
            jacobian[:, k] = (
                self._imbalance(x + FINITE_STEP * np.eye(6)[k], feet, stance, share)[0] - residual
            ) / FINITE_STEP
        self.angles = angles
        return jacobian

    def _solve(
        self, feet: np.ndarray, stance: np.ndarray, share: float, x: np.ndarray
    ) -> tuple[_Trial | None, bool]:
        """(the pose, whether it balances) carrying `share` of the weight, from chassis motion
        `x`: the balance, else the last pose tried (None where the legs could not reach their feet)."""
        tolerance = TOLERANCE * self.legs.total_mass * GRAVITY
        try:
            residual, found = self._imbalance(x, feet, stance, share)
            last = found
            jacobian, exact = _stiffness(self.legs, self.kp, found, stance, share), False
            for _ in range(MAX_ITERATIONS):
                if np.abs(residual).max() < tolerance:
                    return found, True
                step = -np.linalg.solve(jacobian, residual)
                trial, trial_found = self._try(x + step, feet, stance, share)
                last = trial_found or last
                if np.linalg.norm(trial) >= np.linalg.norm(residual) and not exact:
                    # the estimate has gone stale: differences, then halve the step until it shrinks
                    jacobian, exact = self._differences(x, residual, feet, stance, share), True
                    step = -np.linalg.solve(jacobian, residual)
                    trial, trial_found = self._try(x + step, feet, stance, share)
                for _ in range(6):  # halve the step until the imbalance shrinks
                    if np.linalg.norm(trial) < np.linalg.norm(residual):
                        break
                    step = 0.5 * step
                    trial, trial_found = self._try(x + step, feet, stance, share)
                    last = trial_found or last
                else:
                    return last, False
                jacobian += np.outer(trial - residual - jacobian @ step, step) / (step @ step)  # Broyden
                x, residual, found, exact = x + step, trial, trial_found, False
        except np.linalg.LinAlgError:
            return None, False
        return found, False

    def _try(
        self, x: np.ndarray, feet: np.ndarray, stance: np.ndarray, share: float
    ) -> tuple[np.ndarray, _Trial | None]:
        """The imbalance at a pose the solve steps to; infinite where a leg cannot reach its foot
        there (the step went too far)."""
        try:
            return self._imbalance(x, feet, stance, share)
        except np.linalg.LinAlgError:
            return np.full(6, np.inf), None


def check_support(design: Design, robot: str, min_clearance: float) -> SupportCheck:
    """Standing on all legs and on the gait's first group, in equilibrium (module docstring)."""
    model = RobotModel(design, robot)
    actuators = Actuators.of(model)
    legs = Legs(model)
    phases = [("standing on all legs", tuple(range(len(model.limbs))), model.stand_pose)]
    if model.description.gait is not None:  # the support a gait needs at every step: its first group
        gait = Gait(model.description)
        group = gait.groups[0]
        lifted = model.action_to_positions(gait.hold_action()[None])[0]
        phases.append((f"standing on {', '.join(model.limbs[k].name for k in group)}", group, lifted))
    worst, clearance, why = 0.0, np.inf, ""
    for phase, group, pose in phases:  # the first that fails says why
        rest = _rest(model, legs, actuators, pose[legs.index], group)
        loads = np.zeros(model.n_joints)
        loads[legs.index] = np.abs(rest.torques) / actuators.effort_limit[legs.index]
        worst = max(worst, float(loads.max()))
        base = np.concatenate([rest.position, matrices_to_quats(rest.rotation[None])[0]])
        clearance = min(clearance, float(model.root_clearance(base[None])[0]) if rest.share > 0 else 0.0)
        sliding = np.hypot(rest.forces[:, 0], rest.forces[:, 1]) / np.maximum(rest.forces[:, 2], 1e-9)
        if loads.max() > 1.0:
            joint = model.joint_names[int(loads.argmax())]
            carried = "" if rest.share == 1.0 else f" under {rest.share:.0%} of the body's weight"
            why = f"{joint} needs {loads.max():.0%} of its torque limit {phase}{carried}"
        elif rest.failure == "tips":
            why = f"{phase}, the body tips over: its centre of mass lies outside its feet"
        elif rest.failure == "gives way":
            worst = max(worst, 1.0)  # no torque within the limit holds it: the legs fold
            why = f"{phase}, the legs give way under more than {rest.share:.0%} of the body's weight"
        elif sliding.max() > FRICTION:
            leg = model.limbs[int(rest.stance[sliding.argmax()])].name
            why = f"{leg}'s foot needs a friction of {sliding.max():.2f} {phase} (counted on: {FRICTION})"
        elif clearance < min_clearance:
            why = (
                f"the chassis sags to {max(clearance, 0.0) * 1000:.0f} mm above the ground "
                f"{phase} (proposal.min_clearance = {min_clearance * 1000:.0f} mm)"
            )
        if why:
            break
    return SupportCheck(not why, round(1.0 - worst, 4), round(float(clearance), 4), why)


NEAR_FAILURE = 0.02  # scaled distance to a failed design within which the search skips the check


class SupportOracle:
    """`check_support` for many design vectors, each checked once (a search asks repeatedly).
    For the search (`stands`), a design within NEAR_FAILURE (scaled units) of one that failed
    fails without a check: a swarm probes the edge of the feasible region densely."""

    def __init__(self, space: Any, robot: str, min_clearance: float):
        self.space, self.robot, self.min_clearance = space, robot, min_clearance
        self._seen: dict[bytes, SupportCheck] = {}
        self._failed: list[np.ndarray] = []  # scaled designs that failed

    def __call__(self, vector: np.ndarray) -> SupportCheck:
        key = np.round(np.asarray(vector, float), 9).tobytes()
        if key not in self._seen:
            check = check_support(self.space.validate(vector), self.robot, self.min_clearance)
            self._seen[key] = check
            if not check.stands:
                self._failed.append(self.space.to_unit(np.asarray(vector, float)))
        return self._seen[key]

    @property
    def n_checked(self) -> int:
        """Designs checked so far (a design near a failed one is refused without a check)."""
        return len(self._seen)

    def stands(self, vector: np.ndarray) -> bool:
        if self._failed:
            scaled = self.space.to_unit(np.asarray(vector, float))
            if np.linalg.norm(np.asarray(self._failed) - scaled, axis=1).min() < NEAR_FAILURE:
                return False
        return self(vector).stands
