# Parameters of bridge_node (cassie_mujoco_bridge). A ROS 2 params file:
#   bridge_node --ros-args --params-file config/bridge.yaml
# and loadable without ROS: BridgeParams.from_yaml('config/bridge.yaml').
# Every field of cassie_mujoco_bridge/params.py is listed with its default; units in [].
/**:
  ros__parameters:
    mode: lockstep               # 'lockstep' (step when the command of tick k arrives) or 'realtime'
    low_rate_hz: 200.0           # /cassie/state/low_rate rate, sim time; must divide 2000 [Hz]
    ground_truth_rate_hz: 200.0  # /cassie/odom, /cassie/joint_states, foot wrenches [Hz]
    terrain_rate_hz: 10.0        # /downstep/terrain (also published on every change) [Hz]
    release_after_s: 1.0         # release the pelvis hold at this sim time; < 0 = never [s]
    watchdog_realtime_s: 0.25    # realtime: controller silent this long -> named, safe mode (shorter: a deadline miss) [s wall]
    watchdog_lockstep_s: 0.5     # lockstep: controller/planner silent this long -> named, safe mode [s wall]
    discovery_period_s: 0.1      # re-publish state k until the first command arrives [s wall]
    realtime_max_catchup_ticks: 20  # realtime: most ticks stepped back to back when late [-]
    max_sim_time_s: -1.0         # stop the node at this sim time; < 0 = until SIGINT/SIGTERM [s]
    command_latency_ticks: 0     # lockstep: 0 = strict; 1 = pipelined (tick k uses command k-1)
    wait_for_planner: false      # lockstep: step past a low-rate tick once the planner answered it
    wait_for_recorder: false     # step nothing until the recorder says it receives the states (/recorder/ready)
    stats_path: ''               # write the run's statistics (JSON) here at exit; '' = do not
    sim:
      model_path: ''             # '' or 'project' = models/scene.xml, 'reference' = Menagerie, or a path
      timestep_s: 0.0005         # MuJoCo timestep; only 0.0005 is accepted (2 kHz) [s]
      keyframe: home             # keyframe the simulation starts from
      hold_kp_n_per_m: 20000.0   # pelvis hold (start-up): position stiffness [N/m]
      hold_kd_ns_per_m: 1500.0   # pelvis hold: linear damping [N s/m]
      hold_kr_nm_per_rad: 2000.0 # pelvis hold: orientation stiffness [N m/rad]
      hold_dr_nms_per_rad: 50.0  # pelvis hold: angular damping [N m s/rad]
      # watchdog safe mode (with the pelvis hold): tau = -kd * joint velocity, per leg: hip roll, hip yaw, hip pitch,
      # knee, foot [N m s/rad]
      damping_kd_nms_per_rad: [20.0, 20.0, 20.0, 20.0, 5.0]
    terrain:
      max_depth_m: 0.3           # deepest accepted downstep [m]
      expected_step_length_m: 0.3  # foothold to next foothold along x, for automatic placement [m]
      default_length_m: 0.3      # section length when an event gives 0 or NaN (one step) [m]
      min_length_m: 0.25         # shortest accepted finite section (the foot is 0.2 m long) [m]
      approach_height_m: 0.05    # unplanned: drop when the swing foot bottom is below this [m]
      auto_place_steps_ahead: 1  # automatic placement: footholds after the touchdown [-]
      min_swing_s: 0.1           # airborne time before a landing counts as a touchdown [s]
      ground_half_length_m: 500.0  # half length of each ground box along x [m]
      ground_half_width_m: 50.0  # half width of the ground boxes along y [m]
      ground_thickness_m: 1.0    # thickness of the ground boxes [m]
