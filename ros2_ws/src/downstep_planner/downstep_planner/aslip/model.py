"""The actuated SLIP (aSLIP) of the paper, Sec. II-C and III: a point mass on massless legs.

Sagittal plane. The CoM is at (x, z); leg j touches the ground at a fixed point (p_x,j, p_z,j)
while it stands. Its actual length and the unit vector from the foot to the mass are

    r_j = |(x, z) - p_j|,    e_j = ((x, z) - p_j) / r_j,

and the spring between them has the actuated rest length L_j, driven by its acceleration
L_j'' (the input). With the spring deformation s_j = L_j - r_j (> 0 compressed) the force along
the leg, pushing the mass away from the foot, is

    F_j = K(L_j) s_j + D s_j',    K(L) = k0 + k1 L + k2 L^2,                 (paper Eq. F_z)

so that the vertical GRF of the leg is F_z,j = F_j cos(theta_j) = F_j e_z,j, theta_j the leg
angle from the vertical. The mass m obeys Newton's law with the legs in contact,

    m x'' = sum_j F_j e_x,j,    m z'' = sum_j F_j e_z,j - m g.

These are f_aSLIP + g_aSLIP L'' of the paper's direct collocation (Eq. direct_collocation):
the state is (x, z, x', z', L_1, L_1', L_2, L_2'), and L_j'' enters only through L_j'.

Every function here uses arithmetic and the `sqrt` it is given only, so the same expressions
serve numpy (the walker, the tests) and CasADi symbols (the fit: pass `sqrt=casadi.sqrt`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The human subject's mass in the authors' data [kg] (data README).
HUMAN_MASS_KG = 66.5138
GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class AslipParams:
    """The aSLIP's physical parameters: mass, quadratic stiffness K(L) and damping D."""

    stiffness_poly: tuple[float, float, float]  # (k0, k1, k2): K(L) = k0 + k1 L + k2 L^2 [N/m]
    damping: float  # D [N s/m]
    mass_kg: float = HUMAN_MASS_KG
    g_mps2: float = GRAVITY_MPS2

    def __post_init__(self) -> None:
        if len(self.stiffness_poly) != 3:
            raise ValueError(f'stiffness_poly must be (k0, k1, k2), got {self.stiffness_poly!r}')
        if not self.mass_kg > 0.0:
            raise ValueError(f'mass_kg must be > 0, got {self.mass_kg!r}')


def stiffness(params: AslipParams, rest_length):
    """K(L) = k0 + k1 L + k2 L^2 [N/m], the rest-length dependent stiffness (Eq. F_z)."""
    k0, k1, k2 = params.stiffness_poly
    return k0 + (k1 + k2 * rest_length) * rest_length


def stiffness_slope(params: AslipParams, rest_length):
    """dK/dL = k1 + 2 k2 L [N/m^2]."""
    _, k1, k2 = params.stiffness_poly
    return k1 + 2.0 * k2 * rest_length


@dataclass(frozen=True)
class LegKinematics:
    """Length, its rate and the unit vector foot -> mass of one standing leg."""

    length: object  # r [m]
    rate: object  # r' [m/s]
    ex: object  # e_x = sin(theta) (forward lean of the leg) [-]
    ez: object  # e_z = cos(theta) [-]


def leg_kinematics(x, z, xd, zd, foot_x, foot_z, sqrt=np.sqrt) -> LegKinematics:
    """r = |(x, z) - p|, r' = e . (x', z'), e = ((x, z) - p) / r for a foot at p."""
    dx = x - foot_x
    dz = z - foot_z
    r = sqrt(dx * dx + dz * dz)
    ex = dx / r
    ez = dz / r
    return LegKinematics(length=r, rate=ex * xd + ez * zd, ex=ex, ez=ez)


def leg_force(params: AslipParams, rest_length, rest_rate, leg: LegKinematics):
    """F = K(L) s + D s' along the leg, s = L - r (Eq. F_z before the cos(theta)) [N]."""
    s = rest_length - leg.length
    s_rate = rest_rate - leg.rate
    return stiffness(params, rest_length) * s + params.damping * s_rate


def com_acceleration(params: AslipParams, legs, forces):
    """(x'', z'') of the mass from the standing legs' kinematics and axial forces [m/s^2]."""
    ax = 0.0
    az = -params.g_mps2
    for leg, f in zip(legs, forces, strict=True):
        ax = ax + f * leg.ex / params.mass_kg
        az = az + f * leg.ez / params.mass_kg
    return ax, az


def dynamics(params: AslipParams, state, feet, stance, sqrt=np.sqrt):
    """Time derivative of the aSLIP state, and the legs' vertical GRFs.

    state: (x, z, x', z', L_1, L_1', L_2, L_2'); feet: ((p_x,1, p_z,1), (p_x,2, p_z,2));
    stance: (bool, bool), which legs stand. Returns (dstate_without_input, F_z) where
    dstate_without_input is (x', z', x'', z', L_1', 0, L_2', 0): add the inputs L_j'' to the
    rest-length accelerations (entries 5 and 7), f_aSLIP + g_aSLIP L'' of the paper; F_z is
    (F_z,1, F_z,2) with 0 for a leg in the air.
    """
    x, z, xd, zd, l1, l1d, l2, l2d = (state[i] for i in range(8))
    legs, forces, fz = [], [], []
    for j, (rest, rest_rate) in enumerate(((l1, l1d), (l2, l2d))):
        if not stance[j]:
            fz.append(0.0)
            continue
        leg = leg_kinematics(x, z, xd, zd, feet[j][0], feet[j][1], sqrt=sqrt)
        f = leg_force(params, rest, rest_rate, leg)
        legs.append(leg)
        forces.append(f)
        fz.append(f * leg.ez)
    xdd, zdd = com_acceleration(params, legs, forces)
    return (xd, zd, xdd, zdd, l1d, 0.0, l2d, 0.0), tuple(fz)
