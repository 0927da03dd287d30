# The bridge's answer to one /downstep/inject event, published on /downstep/decision for every
# event it receives, in the order received: no event is dropped without a decision. The counts
# make the totals readable from any one message: sequence = accepted_count + rejected_count.

std_msgs/Header header                 # stamp = sim time of the decision
uint32 sequence                        # events received so far, this one included (1, 2, ...) [-]
uint32 accepted_count                  # of those, accepted [-]
uint32 rejected_count                  # of those, rejected [-]
bool accepted                          # this event was accepted [-]
string reason                          # why it was rejected, or what was done [-]
DownstepEvent event                    # the event as received [-]
