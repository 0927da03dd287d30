# Motor torque command from the controller, answering one CassieState tick.

std_msgs/Header header                 # stamp = sim time of the state it answers
uint64 tick                            # tick of the CassieState this command answers [-]
float64[10] torque                     # joint-side torques in actuator order (gear x ctrl) [N m];
                                       # the bridge clamps them to the actuator limits
