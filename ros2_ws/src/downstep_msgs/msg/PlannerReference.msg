# The planner's references for the task-space controller, as trajectory parameters for the
# current step, so that the 2 kHz controller evaluates them without a message per tick.
# Published when a step starts and whenever the plan changes (H-LIP update, downstep detected).
# Time-parameterised curves use the step clock tau = t - t_step_start [s].

std_msgs/Header header                 # stamp = sim time the reference was computed
uint64 state_tick                      # tick of the low-rate CassieState this reference answers [-]
uint64 sequence                        # 1, 2, ...: the planner's count of published references,
                                       # this one included; 0 = not counted (used on arrival) [-]
uint32 step_index                      # index of the current step since walking started [-]
uint8 LEG_LEFT = 0
uint8 LEG_RIGHT = 1
uint8 stance_leg                       # stance leg of the current SSP, LEG_* [-]
uint8 MODE_STAND = 0                   # both feet down, hold CoM over the support
uint8 MODE_WALK = 1                    # SSP/DSP stepping
uint8 mode                             # MODE_* [-]
float64 t_step_start                   # sim time the current SSP started [s]
float64 t_ssp                          # duration of the single-support phase [s]
float64 t_dsp                          # duration of the double-support phase that follows [s]

# Swing foot: Bezier control points over s = tau / t_ssp in [0, 1], world frame [m].
float64[] swing_bezier_x               # [m]
float64[] swing_bezier_y               # [m]
float64[] swing_bezier_z               # [m]

# Vertical CoM and vertical GRFs: cubic Hermite knots over tau in [0, t_ssp + t_dsp] (C1).
float64[] knot_tau                     # knot times [s]
float64[] z_com                        # desired CoM height in the world frame at the knots [m]
float64[] dz_com                       # its time derivative at the knots [m/s]
float64[] grf_stance                   # desired vertical GRF on the stance foot [N]
float64[] dgrf_stance                  # its time derivative [N/s]
float64[] grf_swing                    # desired vertical GRF on the swing foot (zero in SSP) [N]
float64[] dgrf_swing                   # its time derivative [N/s]

float64 heading                        # desired pelvis and stance/swing hip yaw heading [rad]
float64 velocity_x                     # commanded forward speed [m/s]
float64 velocity_y                     # commanded lateral speed [m/s]
float64 ground_height                  # expected ground height under the swing foot [m]
float64 slope                          # H-LIP ground slope theta used for this step [rad]
uint8 DOWNSTEP_NONE = 0
uint8 DOWNSTEP_PLANNED = 1             # a known downstep ahead or under way
uint8 DOWNSTEP_DETECTED = 2            # an unplanned downstep found from swing-foot penetration
uint8 downstep_status                  # DOWNSTEP_* [-]
float64 downstep_depth                 # known or estimated depth, positive = down [m]
int32 steps_since_downstep             # n_ds: 0 on the downstep, 1 on the step after, -1 none [-]
