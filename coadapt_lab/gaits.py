"""An open-loop tripod gait in action space: a sanity check that designs can walk at all."""

from __future__ import annotations

import math

import numpy as np

TRIPOD_A = (0, 3, 4)  # legs 1, 4, 5 (left front, right middle, left rear)
TRIPOD_B = (1, 2, 5)  # legs 2, 3, 6


def tripod_action(
    step: int,
    control_hz: float,
    period: float = 1.0,  # s per gait cycle
    swing: float = 0.8,  # base-joint amplitude, action units
    lift: float = 0.3,  # shoulder lift during the swing, action units
    press: float = 0.9,  # shoulder push down during the stance (the actuators sag under load)
) -> np.ndarray:
    """(18,) action at `step`: each tripod swings forward lifted, then pushes back pressed onto the ground."""
    phase = 2 * math.pi * step / (period * control_hz)
    action = np.zeros(18)
    for legs, offset in ((TRIPOD_A, 0.0), (TRIPOD_B, math.pi)):
        phi = phase + offset
        for leg in legs:
            action[3 * leg] = swing * math.cos(phi)
            action[3 * leg + 1] = lift * max(0.0, -math.sin(phi)) - press * max(0.0, math.sin(phi))
    return action


def tripod_hold_action(lift: float = 0.6) -> np.ndarray:
    """(18,) action that lifts tripod B's shoulders and leaves tripod A standing: the support
    a tripod gait needs at every step."""
    action = np.zeros(18)
    for leg in TRIPOD_B:
        action[3 * leg + 1] = lift
    return action
