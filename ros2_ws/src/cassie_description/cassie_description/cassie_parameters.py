"""The numbers of the project's Cassie model: one table of links, joints, actuators and sensors.

Every physical number (masses, inertias, link offsets and orientations, joint axes, ranges, refs,
springs, damping, armature, closed chains, actuators, sensors, the `home` keyframe, collision
geometry) is the one of the MuJoCo Menagerie model `agility_cassie` (MIT, (c) 2022 Agility
Robotics), read from its cassie.xml. The visual geometry is the project's own: one primitive per
body in place of the reference's meshes, sized from the meshes' bounding boxes.

Only the left leg is tabulated; the right leg is its mirror image in the pelvis' sagittal plane
(see `mirror_axis` and `model_builder.mirror_link`). The reference's right leg is that mirror
image to the last digit, except for three numbers kept here as the reference has them
(`InertialSpec.right_pos_m`, `CapsuleSpec.right_fromto_m`).

Frames and units follow MJCF: positions in m in the parent body's frame, body orientations as
`xyaxes` (the body's x and y axes in the parent frame), angles in degrees, inertias about the
centre of mass in the body frame, `fullinertia` order (ixx, iyy, izz, ixy, ixz, iyz).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from cassie_description.constants import IMU_SITE

Vec3 = tuple[float, float, float]
FromTo = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class InertialSpec:
    """Mass properties of one body."""

    pos_m: Vec3  # centre of mass in the body frame [m]
    mass_kg: float  # [kg]
    fullinertia_kg_m2: tuple[float, ...]  # ixx iyy izz ixy ixz iyz about the CoM [kg m^2]
    # The reference does not mirror the right hip roll's CoM (its y stays +0.0001 m, 0.1 mm);
    # kept as the reference has it.
    right_pos_m: Vec3 | None = None  # CoM on the right leg if not the mirror [m]

    def __post_init__(self):
        if self.mass_kg <= 0.0:
            raise ValueError(f'mass_kg must be > 0, got {self.mass_kg}')
        if len(self.fullinertia_kg_m2) != 6:
            raise ValueError('fullinertia_kg_m2 needs 6 values: ixx iyy izz ixy ixz iyz')


@dataclass(frozen=True)
class JointSpec:
    """One joint about the body's z axis (hinge) or about its origin (ball)."""

    type: str  # 'hinge' or 'ball'
    range_deg: tuple[float, float] | None = None  # limits [deg]; None: unlimited
    ref_deg: float = 0.0  # joint angle in the body's nominal pose (qpos0) [deg]
    stiffness_n_m_per_rad: float = 0.0  # spring about springref = 0 [N m/rad]
    damping_n_m_s_per_rad: float = 0.0  # viscous damping [N m s/rad]
    armature_kg_m2: float = 0.0  # reflected rotor inertia [kg m^2]

    def __post_init__(self):
        if self.type not in ('hinge', 'ball'):
            raise ValueError(f"joint type must be 'hinge' or 'ball', got {self.type!r}")
        if self.range_deg is not None and not self.range_deg[0] < self.range_deg[1]:
            raise ValueError(
                f'range_deg must be (lower, upper) with lower < upper: {self.range_deg}'
            )
        if min(self.stiffness_n_m_per_rad, self.damping_n_m_s_per_rad, self.armature_kg_m2) < 0:
            raise ValueError('stiffness, damping and armature must be >= 0')


@dataclass(frozen=True)
class CapsuleSpec:
    """A collision capsule (or, for the pelvis, another primitive) as in the reference."""

    radius_m: float  # [m]
    fromto_m: FromTo  # segment end points in the body frame [m]
    leg_class: bool = True  # True: collision bits of its leg (left 2/4, right 4/2); False: 1/0
    # The reference does not mirror two right-tarsus capsules (their z stays +0.00092 m, 0.9 mm);
    # kept as the reference has them so the contact geometry is the reference's.
    right_fromto_m: FromTo | None = None  # end points on the right leg if not the mirror [m]


@dataclass(frozen=True)
class VisualSpec:
    """A visual primitive (group 2, no collision); pos or fromto in the body frame."""

    type: str  # 'box', 'capsule', 'cylinder' or 'ellipsoid'
    size_m: tuple[float, ...]  # MJCF size: half-sizes; radius (and half-length) [m]
    material: str  # one of MATERIALS
    pos_m: Vec3 = (0.0, 0.0, 0.0)  # centre [m]; ignored when fromto_m is given
    fromto_m: FromTo | None = None  # segment end points [m]

    def __post_init__(self):
        if self.type not in ('box', 'capsule', 'cylinder', 'ellipsoid'):
            raise ValueError(f'visual type {self.type!r} is not box/capsule/cylinder/ellipsoid')
        if self.material not in MATERIALS:
            raise ValueError(f'material {self.material!r} is not one of {sorted(MATERIALS)}')


@dataclass(frozen=True)
class LinkSpec:
    """One body of the left leg: where it sits on its parent, its mass, joint and geometry."""

    name: str  # MJCF name without the 'left-'/'right-' prefix
    parent: str  # parent link name (without prefix), or 'pelvis'
    pos_m: Vec3  # body origin in the parent frame [m]
    xyaxes: tuple[float, ...] | None  # body x and y axes in the parent frame; None: identity
    inertial: InertialSpec
    joint: JointSpec | None  # None: welded to the parent
    mirror_axis: str  # body axis that the left/right mirror flips: 'y' or 'z'
    visual: VisualSpec
    collision: tuple[CapsuleSpec, ...] = field(default_factory=tuple)

    def __post_init__(self):
        if self.mirror_axis not in ('y', 'z'):
            raise ValueError(f"mirror_axis must be 'y' or 'z', got {self.mirror_axis!r}")


# rgba of the visual materials (the reference uses a texture on meshes).
MATERIALS = {
    'cassie-shell': (0.2, 0.42, 0.52, 1.0),  # pelvis, thigh, knee
    'cassie-dark': (0.16, 0.17, 0.19, 1.0),  # hip motors, foot crank
    'cassie-metal': (0.62, 0.64, 0.67, 1.0),  # rods, shin, tarsus
    'cassie-spring': (0.85, 0.45, 0.12, 1.0),  # leaf springs
    'cassie-foot': (0.10, 0.10, 0.10, 1.0),  # feet
}

TIMESTEP_S = 0.0005  # the reference's timestep: Cassie's controller runs at 2 kHz [s]
GEOM_SOLREF = (0.005, 1.0)  # default solref of every geom (timeconst [s], dampratio [-])
EQUALITY_SOLREF = (0.005, 1.0)  # solref of the closed-chain `connect` equalities
GEOM_CONDIM = 1  # default condim of the robot's geoms (the floor's condim 3 wins in contact)

# Collision bits (contype, conaffinity): the two legs collide with each other, not with
# themselves; the pelvis and hips touch only the ground (which has conaffinity 15).
COLLISION_BITS_BODY = (1, 0)
COLLISION_BITS = {'left': (2, 4), 'right': (4, 2)}

PELVIS_INITIAL_POS_M = (0.0, 0.0, 1.1)  # body pos of the pelvis, qpos0 of the free joint [m]
PELVIS_INERTIAL = InertialSpec(
    pos_m=(0.05066, 0.000346, 0.02841),
    mass_kg=10.33,
    fullinertia_kg_m2=(0.085821, 0.049222, 0.08626, 1.276e-05, -0.00016022, -0.000414),
)
PELVIS_VISUAL = VisualSpec(
    'ellipsoid', (0.14, 0.2, 0.13), 'cassie-shell', pos_m=(0.02, 0.0, 0.027)
)
# Pelvis collision: an ellipsoid (type ellipsoid, size are its semi-axes) and two capsules.
PELVIS_COLLISION_ELLIPSOID = ((0.15, 0.12, 0.13), (0.03, 0.0, 0.03))  # size [m], pos [m]
PELVIS_COLLISION_CAPSULES = (
    CapsuleSpec(0.095, (-0.04, 0.14, 0.01, 0.02, 0.14, 0.01), leg_class=False),
    CapsuleSpec(0.095, (-0.04, -0.14, 0.01, 0.02, -0.14, 0.01), leg_class=False),
)
IMU_SITE_POS_M = (0.03155, 0.0, -0.07996)  # IMU site in the pelvis frame [m]
IMU_SITE_SIZE_M = 0.01  # radius of the site sphere (visual only) [m]
TRACK_CAMERA = {'name': 'track', 'pos_m': (0.0, -3.0, 1.0), 'zaxis': (0.0, -1.0, 0.5)}
SPOTLIGHT = {'name': 'spotlight', 'pos_m': (0.0, -1.0, 2.0)}  # targets the pelvis CoM

# Hip links sit on the pelvis at (x, +-y, z); everything else is mirrored by its parent's axis.
HIP_ROLL_POS_IN_PELVIS_M = (0.021, 0.135, 0.0)

# The left leg, parents before children (the order of the MJCF tree, depth first).
LEFT_LEG = (
    LinkSpec(
        name='hip-roll',
        parent='pelvis',
        pos_m=HIP_ROLL_POS_IN_PELVIS_M,
        xyaxes=(0, 0, -1, 0, 1, 0),
        inertial=InertialSpec(
            (-0.01793, 0.0001, -0.04428),
            1.82,
            (0.003431, 0.003793, 0.002135, -6.65e-07, -0.00084, 3.99e-06),
            right_pos_m=(-0.01793, 0.0001, -0.04428),
        ),
        joint=JointSpec(
            'hinge', range_deg=(-15, 22.5), damping_n_m_s_per_rad=1, armature_kg_m2=0.038125
        ),
        mirror_axis='y',
        visual=VisualSpec(
            'cylinder', (0.055, 0.048), 'cassie-dark', pos_m=(-0.025, 0.009, -0.068)
        ),
    ),
    LinkSpec(
        name='hip-yaw',
        parent='hip-roll',
        pos_m=(0, 0, -0.07),
        xyaxes=(0, 0, 1, 0, 1, 0),
        inertial=InertialSpec(
            (0, -1e-05, -0.034277),
            1.171,
            (0.002443, 0.002803, 0.000842, -4e-08, 2.462e-07, -2.71e-08),
        ),
        joint=JointSpec(
            'hinge', range_deg=(-22.5, 22.5), damping_n_m_s_per_rad=1, armature_kg_m2=0.038125
        ),
        mirror_axis='y',
        visual=VisualSpec('cylinder', (0.045, 0.06), 'cassie-dark', pos_m=(0, 0, -0.08)),
    ),
    LinkSpec(
        name='hip-pitch',
        parent='hip-yaw',
        pos_m=(0, 0, -0.09),
        xyaxes=(0, 0, -1, 1, 0, 0),
        inertial=InertialSpec(
            (0.05946, 5e-05, -0.03581),
            5.52,
            (0.010898, 0.029714, 0.030257, -0.0002669, -5.721e-05, 9.17e-06),
        ),
        joint=JointSpec(
            'hinge', range_deg=(-50, 80), damping_n_m_s_per_rad=1, armature_kg_m2=0.09344
        ),
        mirror_axis='z',
        visual=VisualSpec('box', (0.12, 0.065, 0.085), 'cassie-shell', pos_m=(0.06, 0, -0.038)),
        collision=(CapsuleSpec(0.08, (0, 0, -0.05, 0.12, 0, -0.05), leg_class=False),),
    ),
    LinkSpec(
        name='achilles-rod',
        parent='hip-pitch',
        pos_m=(0, 0, 0.045),
        xyaxes=(0.7922, -0.60599, -0.072096, 0.60349, 0.79547, -0.054922),
        inertial=InertialSpec(
            (0.24719, 0, 0), 0.1567, (3.754e-06, 0.004487, 0.004488, -3.74e-08, -1.61e-08, 0)
        ),
        joint=JointSpec('ball', damping_n_m_s_per_rad=0.01),
        mirror_axis='z',
        visual=VisualSpec('capsule', (0.008,), 'cassie-metal', fromto_m=(0, 0, 0, 0.5012, 0, 0)),
    ),
    LinkSpec(
        name='knee',
        parent='hip-pitch',
        pos_m=(0.12, 0, 0.0045),
        xyaxes=(0.70711, -0.70711, 0, 0.70711, 0.70711, 0),
        inertial=InertialSpec(
            (0.023, 0.03207, -0.002181),
            0.7578,
            (0.001376, 0.0010335, 0.0021637, -0.00039744, -4.085e-05, -5.374e-05),
        ),
        joint=JointSpec(
            'hinge',
            range_deg=(-164, -37),
            ref_deg=-45,
            damping_n_m_s_per_rad=1,
            armature_kg_m2=0.09344,
        ),
        mirror_axis='z',
        visual=VisualSpec('box', (0.066, 0.072, 0.028), 'cassie-shell', pos_m=(0.0175, 0.0235, 0)),
    ),
    LinkSpec(
        name='knee-spring',
        parent='knee',
        pos_m=(0.06068, 0.08241, 0),
        xyaxes=None,
        inertial=InertialSpec(
            (0.0836, 0.0034, 0), 0.186, (5.215e-05, 0.00041205, 0.0003669, 6.87e-06, 0, 0)
        ),
        joint=None,
        mirror_axis='z',
        visual=VisualSpec('box', (0.07, 0.013, 0.035), 'cassie-spring', pos_m=(0.07, 0, 0)),
    ),
    LinkSpec(
        name='shin',
        parent='knee',
        pos_m=(0.06068, 0.04741, 0),
        xyaxes=None,
        inertial=InertialSpec(
            (0.18338, 0.001169, 0.0002123),
            0.577,
            (0.00035939, 0.014728, 0.014707, -0.00020981, 2.266e-05, -1.2e-07),
        ),
        joint=JointSpec(
            'hinge', range_deg=(-20, 20), stiffness_n_m_per_rad=1500, damping_n_m_s_per_rad=0.1
        ),
        mirror_axis='z',
        visual=VisualSpec(
            'capsule', (0.03,), 'cassie-metal', fromto_m=(-0.03, 0.01, 0, 0.43476, 0.02, 0)
        ),
        collision=(
            CapsuleSpec(0.04, (-0.06, 0, 0, 0.17, -0.01, 0)),
            CapsuleSpec(0.027, (0.17, -0.023, 0, 0.38, 0, 0)),
            CapsuleSpec(0.025, (-0.045, 0.045, 0, 0.43476, 0, 0)),
        ),
    ),
    LinkSpec(
        name='tarsus',
        parent='shin',
        pos_m=(0.43476, 0.02, 0),
        xyaxes=(0.52992, 0.84805, 0, -0.84805, 0.52992, 0),
        inertial=InertialSpec(
            (0.11046, -0.03058, -0.00131),
            0.782,
            (0.00039238, 0.013595, 0.013674, 0.00023651, -4.987e-05, -4.82e-06),
        ),
        joint=JointSpec('hinge', range_deg=(50, 170), ref_deg=58, damping_n_m_s_per_rad=0.1),
        mirror_axis='z',
        visual=VisualSpec(
            'capsule', (0.024,), 'cassie-metal', fromto_m=(0, -0.01, 0, 0.408, -0.04, 0)
        ),
        collision=(
            CapsuleSpec(
                0.028,
                (0.01, -0.03059, 0.00092, 0.23, -0.04, 0),
                right_fromto_m=(0.01, -0.03059, 0.00092, 0.23, -0.04, 0),
            ),
            CapsuleSpec(
                0.033,
                (0.04, -0.07, 0.00092, 0.208, -0.04, 0),
                right_fromto_m=(0.04, -0.07, 0.00092, 0.208, -0.04, 0),
            ),
            CapsuleSpec(0.02, (0.208, -0.04, 0, 0.43, -0.04, 0)),
        ),
    ),
    LinkSpec(
        name='heel-spring',
        parent='tarsus',
        pos_m=(-0.01269, -0.03059, 0.00092),
        xyaxes=(-0.91211, 0.40829, 0.036948, -0.40992, -0.90952, -0.068841),
        inertial=InertialSpec(
            (0.081, 0.0022, 0), 0.126, (2.959e-05, 0.00022231, 0.0002007, 7.15e-06, -6e-07, 1e-07)
        ),
        joint=JointSpec('hinge', stiffness_n_m_per_rad=1250),
        mirror_axis='z',
        visual=VisualSpec(
            'box', (0.0625, 0.0145, 0.02), 'cassie-spring', pos_m=(0.0625, -0.0015, 0)
        ),
    ),
    LinkSpec(
        name='foot-crank',
        parent='tarsus',
        pos_m=(0.058, -0.034, 0.02275),
        xyaxes=None,
        inertial=InertialSpec(
            (0.00493, 2e-05, -0.00215),
            0.1261,
            (2.6941e-05, 4.9621e-05, 6.3362e-05, -2.1e-09, -3.9623e-06, -1.09e-08),
        ),
        joint=JointSpec('hinge', range_deg=(-140, -30), damping_n_m_s_per_rad=1),
        mirror_axis='z',
        visual=VisualSpec('box', (0.041, 0.022, 0.013), 'cassie-dark', pos_m=(0.02, 0, -0.003)),
    ),
    LinkSpec(
        name='plantar-rod',
        parent='foot-crank',
        pos_m=(0.055, 0, -0.00791),
        xyaxes=None,
        inertial=InertialSpec(
            (0.17792, 0, 0), 0.1186, (2.779e-06, 0.001774, 0.001775, -2.34e-08, -8.1e-09, 0)
        ),
        joint=JointSpec('hinge'),
        mirror_axis='z',
        visual=VisualSpec('capsule', (0.007,), 'cassie-metal', fromto_m=(0, 0, 0, 0.35012, 0, 0)),
    ),
    LinkSpec(
        name='foot',
        parent='tarsus',
        pos_m=(0.408, -0.04, 0),
        xyaxes=None,
        inertial=InertialSpec(
            (0.00474, 0.02748, -0.00014),
            0.1498,
            (0.00017388, 0.00016793, 0.00033261, 0.00011814, 1.36e-06, -4e-07),
        ),
        joint=JointSpec(
            'hinge', range_deg=(-140, -30), damping_n_m_s_per_rad=1, armature_kg_m2=0.01225
        ),
        mirror_axis='z',
        visual=VisualSpec(
            'box',
            (0.016, 0.016),
            'cassie-foot',
            fromto_m=(-0.052821, 0.092622, 0, 0.069746, -0.010224, 0),
        ),
        # The contact geom: ONE capsule along the sole (a line foot), touching at its two ends.
        collision=(CapsuleSpec(0.02, (-0.052821, 0.092622, 0, 0.069746, -0.010224, 0)),),
    ),
)

# Closed chains, per side: (body1, body2, anchor in body1's frame [m]) of a `connect` equality.
CLOSED_CHAINS = (
    ('plantar-rod', 'foot', (0.35012, 0, 0)),
    ('achilles-rod', 'heel-spring', (0.5012, 0, 0)),
)


@dataclass(frozen=True)
class MotorSpec:
    """A motor on a joint of the same name: joint torque = gear * ctrl."""

    joint: str  # leg joint name without prefix
    gear: float  # joint torque per unit ctrl (the transmission ratio) [N m per unit]
    ctrl_limit: float  # |ctrl| <= ctrl_limit (motor torque) [N m]
    max_rpm: float  # maximum no-load motor speed, kept as the actuator's user datum [rpm]


MOTORS = (
    MotorSpec('hip-roll', 25, 4.5, 2900),
    MotorSpec('hip-yaw', 25, 4.5, 2900),
    MotorSpec('hip-pitch', 16, 12.2, 1300),
    MotorSpec('knee', 16, 12.2, 1300),
    MotorSpec('foot', 50, 0.9, 5500),
)


@dataclass(frozen=True)
class SensorSpec:
    """One sensor; `user` is the reference's encoder resolution in bits (0: none)."""

    name: str  # without prefix for leg sensors
    type: str  # 'actuatorpos', 'jointpos', 'framequat', 'gyro', 'accelerometer', 'magnetometer'
    target: str  # actuator/joint name without prefix, or the site for the IMU sensors
    user: int = 0  # absolute encoder bits
    noise: float = 0.0  # standard deviation of the sensor noise [sensor unit]
    cutoff: float = 0.0  # |reading| clamp [sensor unit]; 0: none


# Per leg, in the reference's order (left leg, then right leg, then the IMU).
LEG_SENSORS = (
    SensorSpec('hip-roll-input', 'actuatorpos', 'hip-roll', user=13),
    SensorSpec('hip-yaw-input', 'actuatorpos', 'hip-yaw', user=13),
    SensorSpec('hip-pitch-input', 'actuatorpos', 'hip-pitch', user=13),
    SensorSpec('knee-input', 'actuatorpos', 'knee', user=13),
    SensorSpec('foot-input', 'actuatorpos', 'foot', user=18),
    SensorSpec('shin-output', 'jointpos', 'shin', user=18, noise=2e-4),
    SensorSpec('tarsus-output', 'jointpos', 'tarsus', user=18, noise=2e-4),
    SensorSpec('foot-output', 'jointpos', 'foot', user=13),
)
IMU_SENSORS = (
    SensorSpec('pelvis-orientation', 'framequat', IMU_SITE),
    SensorSpec('pelvis-angular-velocity', 'gyro', IMU_SITE, noise=5e-4, cutoff=34.9),
    SensorSpec('pelvis-linear-acceleration', 'accelerometer', IMU_SITE, noise=1e-2, cutoff=157),
    SensorSpec('pelvis-magnetometer', 'magnetometer', IMU_SITE),
)

# Keyframe `home`: standing, feet on the ground (pelvis z 1.0059 m); qpos in the model's order
# (free joint x y z qw qx qy qz, then per leg hip roll, yaw, pitch, achilles quat (4), knee, shin,
# tarsus, heel spring, foot crank, plantar rod, foot) [m, rad].
HOME_QPOS = (
    0, 0, 1.0059301, 1, 0, 0, 0,
    0.00449956, 0, 0.497301, 0.97861, -0.0164104, 0.0177766, -0.204298,
    -1.1997, 0, 1.42671, -2.25907e-06, -1.52439, 1.50645, -1.59681,
    -0.00449956, 0, 0.497301, 0.97874, 0.0038687, -0.0151572, -0.204509,
    -1.1997, 0, 1.42671, 0, -1.52439, 1.50645, -1.59681,
)  # fmt: skip


# --- the scene (the project's own look; not part of the robot) ---------------------------------

# Contact attributes of the floor and of every terrain geom (model_builder.add_ground_geom): set
# explicitly because the robot's default (contype = conaffinity = 0, condim 1) reaches every geom
# of a scene that includes cassie.xml. conaffinity 15 touches the pelvis/hips (1) and legs (2, 4).
GROUND_CONTACT = {
    'contype': 0,  # the ground does not initiate contacts; the robot's geoms do
    'conaffinity': 15,  # bits 1 (pelvis, hips), 2 (left leg), 4 (right leg), 8 (spare)
    'condim': 3,  # frictional point contact
    'friction': (1.0, 0.005, 0.0001),  # sliding [-], torsional [m], rolling [m]
    'solref': (0.005, 1.0),  # timeconst [s], dampratio [-] (the robot's geom default)
    'group': 0,  # visible by default
}

SCENE = {
    'stat_center_m': (0.0, 0.0, 0.55),  # centre of the default free camera view [m]
    'stat_extent_m': 1.1,  # size of the scene for the default view [m]
    'headlight': {'diffuse': (0.6, 0.6, 0.6), 'ambient': (0.3, 0.3, 0.3), 'specular': (0, 0, 0)},
    'haze_rgba': (0.7, 0.78, 0.85, 1.0),
    'azimuth_deg': 150,
    'elevation_deg': -20,
    'skybox': {
        'rgb1': (0.62, 0.74, 0.86),
        'rgb2': (0.92, 0.94, 0.96),
        'width': 512,
        'height': 3072,
    },
    'ground_texture': {
        'rgb1': (0.42, 0.44, 0.45),
        'rgb2': (0.34, 0.36, 0.37),
        'mark': 'edge',
        'markrgb': (0.75, 0.75, 0.75),
        'width': 512,
        'height': 512,
    },
    # texuniform: texrepeat is repeats per metre; a checker texture holds 2 x 2 squares, so one
    # square is 0.5 m and distances (the downstep's position) are readable in a rendering.
    'ground_material': {'texuniform': 'true', 'texrepeat': (1, 1), 'reflectance': 0.1},
    'light': {'pos': (0.0, 0.0, 4.0), 'dir': (0.0, 0.0, -1.0), 'directional': 'true'},
    'floor_size_m': (0.0, 0.0, 0.125),  # infinite plane; 0.125 m grid spacing when rendered
}
