# The task-space controller's report, one per answered state tick.

std_msgs/Header header                 # stamp = sim time of the state answered
uint64 tick                            # tick answered [-]
uint8 DOMAIN_STAND = 0
uint8 DOMAIN_SSP = 1
uint8 DOMAIN_DSP = 2
uint8 domain                           # DOMAIN_* [-]
uint8 stance_leg                       # PlannerReference.LEG_* [-]
int32 qp_status                        # OSQP status_val of this tick's solve (1 = solved) [-]
int32 qp_iterations                    # OSQP iterations [-]
float64 qp_solve_time                  # wall time of OSQP update + solve [s]
float64 tick_time                      # wall time of the whole controller tick [s]
bool backup_in_use                     # the single-support backup QP answered this tick [-]
bool fallback_in_use                   # every QP failed; the safe fallback law answered [-]
float64 grf_left_z                     # vertical GRF on the left foot from the QP [N]
float64 grf_right_z                    # vertical GRF on the right foot from the QP [N]
float64 grf_left_lower                 # lower bound of the left GRF band (NaN: no band) [N]
float64 grf_left_upper                 # upper bound of the left GRF band [N]
float64 grf_right_lower                # lower bound of the right GRF band [N]
float64 grf_right_upper                # upper bound of the right GRF band [N]
float64 z_com_desired                  # desired CoM height [m]
float64 z_com_actual                   # CoM height from the controller's model [m]
