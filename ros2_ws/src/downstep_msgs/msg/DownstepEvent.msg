# A downstep to set up in the terrain. Published on /downstep/inject by a user or the run script;
# the bridge validates it and shapes the terrain. Planned events accepted by the bridge are
# re-published on /downstep/announce with the section placement resolved, for the planner.

std_msgs/Header header                 # stamp = sim time of the request (zero: now)
uint8 KIND_PLANNED = 0                 # section lowered before the robot reaches it; planner told
uint8 KIND_UNPLANNED = 1               # section level until the swing foot approaches, then drops
uint8 kind                             # one of KIND_* [-]
float64 depth                          # how far the section is lowered, positive = down [m]
float64 length                         # length of the lowered section along x; inf = a curb [m];
                                       # 0 or NaN = default (one step)
float64 x_start                        # world x where the section begins [m]; NaN = automatic
                                       # placement (bridge places it so exactly one foot lands in it)
