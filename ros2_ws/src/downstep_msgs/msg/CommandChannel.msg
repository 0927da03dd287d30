# The bridge's command channel of this run, latched on /cassie/command_channel (GRAPH.md).
# The bridge draws `token` at random when it starts and takes torque commands from `topic` only:
# a command published anywhere else (/cassie/torque_command, another run's channel) never
# reaches it, and a flood there cannot push the controller's command out of its queue. The
# controller publishes its commands on `topic` once it has this message.

uint64 token                           # per-run token, drawn at random, never 0 [-]
string topic                           # /cassie/torque_command/run_<token as 16 hex digits> [-]
