# The terrain as the bridge has it: published on /downstep/terrain when it changes and at 10 Hz.

std_msgs/Header header                 # stamp = sim time
bool active                            # a downstep section exists (armed or lowered) [-]
uint8 kind                             # DownstepEvent.KIND_* of the section [-]
float64 depth                          # requested depth, positive = down [m]
float64 current_depth                  # depth the section has now (0 while an unplanned one is armed) [m]
float64 x_start                        # world x where the section begins [m]
float64 x_end                          # world x where the section ends (inf for a curb) [m]
float64 drop_time                      # sim time the section dropped (NaN: not yet / planned) [s]
