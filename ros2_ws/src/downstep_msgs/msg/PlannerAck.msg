# The planner's answer to one /cassie/state/low_rate state, published after the references that
# state produced (none, most of the time). A bridge with wait_for_planner steps past a low-rate
# tick only once it holds the answer to it, and passes the answer on in CassieState
# (planner_tick, planner_references) so that the controller evaluates the same references
# whatever the machine load (GRAPH.md, "The lockstep protocol").

std_msgs/Header header                 # stamp = sim time of the answered state
uint64 tick                            # tick of the answered low-rate state [-]
uint64 references_published            # PlannerReference messages published so far (the last
                                       # one's sequence), this answer's included [-]
