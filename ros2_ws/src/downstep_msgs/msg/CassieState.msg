# Full robot state, published by the bridge once per simulation tick (2 kHz of sim time).
# Arrays follow MuJoCo's qpos/qvel order of the loaded model; resolve indices by joint name
# (cassie_description.constants.CassieIndices), never by hard-coded position.

std_msgs/Header header                 # stamp = sim time; frame_id = "world"
uint64 tick                            # simulation tick counter since reset [-]

float64[] qpos                         # generalized positions, nq entries [m, rad; quaternions w,x,y,z]
float64[] qvel                         # generalized velocities, nv entries [m/s, rad/s]

geometry_msgs/Pose pelvis_pose         # pelvis in the world frame [m], orientation quaternion [-]
geometry_msgs/Twist pelvis_twist       # pelvis twist in the world frame: linear [m/s], angular [rad/s]

geometry_msgs/Point com_position       # whole-body centre of mass in the world frame [m]
geometry_msgs/Vector3 com_velocity     # its velocity in the world frame [m/s]

geometry_msgs/Point left_foot_position   # left foot contact-capsule centre in the world frame [m]
geometry_msgs/Point right_foot_position  # right foot contact-capsule centre in the world frame [m]
geometry_msgs/Wrench left_foot_wrench    # ground on left foot, world frame, about the capsule centre [N, N m]
geometry_msgs/Wrench right_foot_wrench   # ground on right foot, world frame, about the capsule centre [N, N m]
bool left_contact                        # left foot touches the terrain [-]
bool right_contact                       # right foot touches the terrain [-]

float64[10] applied_torque             # joint torques applied this tick, actuator order [N m]
uint8 MODE_HELD = 0                    # pelvis held by the bridge (start-up)
uint8 MODE_RUNNING = 1                 # pelvis free, commanded torques applied
uint8 MODE_DAMPING = 2                 # watchdog: safe damping mode, commands ignored
uint8 mode                             # one of MODE_* [-]

geometry_msgs/Vector3 angular_momentum # whole-body (centroidal) angular momentum about the CoM, world frame [kg m^2/s]

# Lockstep with the planner (GRAPH.md, "The lockstep protocol"): the planner's answer
# (downstep_msgs/PlannerAck) the bridge held when it stepped past the last low-rate tick before
# this state. The controller evaluates exactly the first planner_references references
# (PlannerReference.sequence 1 .. planner_references), waiting for any not yet received.
int64 planner_tick                     # the low-rate tick that answer is for; -1 = none yet [-]
int64 planner_references               # references that answer counted; -1 = not gated (no
                                       # planner in lockstep: use every reference on arrival) [-]
