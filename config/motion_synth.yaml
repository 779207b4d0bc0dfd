# Parameters of the motion_synth node (every one it declares; `ros2 param describe` gives ranges).
# Used by launch/motion_synth.launch.py; pass another file with config:=/path/to/file.yaml.
/**:
  ros__parameters:
    autostart: true             # configure + activate on start-up (false: drive it with ros2 lifecycle)
    # model (read on configure)
    checkpoint: ''              # '' = the shipped default model; a .safetensors path; 'zero_velocity' baseline
    device: cpu                 # cpu, cuda, cuda:N or mps (no GPU: falls back to cpu with a warning)
    num_threads: 1              # torch CPU threads (0 = torch default)
    traced_inference: true      # the network as a frozen TorchScript trace (same numbers, ~0.6 of the CPU)
    random_seed: -1             # seed of the model's noise for reproducible output (-1 = random)
    # timing (read on configure)
    fps: 30.0                   # output frame rate, Hz (interpolated if it differs from the model's)
    planning: receding          # receding: every new seed frame re-plans (while input is fresh); played: whole horizons
    replan_blend_s: 0.1         # receding: cross-fade from what plays into a new plan over this long
    horizon_s: 1.0              # seconds of each prediction played (<= the model's horizon)
    generation_lead_s: 0.25     # generate the next horizon when this much queued motion is left
    max_frame_lag_s: 0.1        # timer further behind the clock (starved CPU): skip past frames (0 = never)
    frame_thread_priority: 0    # 1-99: SCHED_FIFO frame thread (needs CAP_SYS_NICE / ulimit -r); 0 = normal
    seed_timeout_s: 0.5         # input older than this is stale: continue from own output
    latency_compensation: true  # skip the predicted past of input horizons (needs horizon_s < model horizon)
    blend_s: 0.3                # ease a horizon seeded from input in from where the output is (0 = off)
    max_blend_m: 2.0            # a larger mismatch is a real jump: not blended
    # run-time motion-matching guards (read on configure; need a model with a motion-matching database)
    motion_matching: true       # false = the bare network
    match_on_switch: true       # after a label switch, seed from the nearest real window of the new label
    max_pose_distance_m: 0.045  # a horizon further from real poses of the label has drifted (0 = never)
    speed_tolerance: 0.25       # ... or one whose limb speed is off the label's real mean by this fraction
    match_blend_s: 0.5          # a re-anchored horizon eases in over this long
    real_fallback: true         # a prediction from a matched window that drifts too: play real motion
    # frames and control
    frame_id: world             # output frame; seeds must carry it (or an empty frame_id)
    default_label: walk         # label on start-up ('' = walk if the model has it, else its first label)
    label: ''                   # run-time label (also via the control_label topic); '' = default_label
    max_abs_position_m: 100.0   # seed coordinates beyond this are rejected
    max_joint_speed_m_s: 20.0   # a faster jump between seed frames starts a new seed track
    # input limits and faults (read on configure)
    max_input_bytes: 65536      # serialized input messages larger than this are dropped unread
    max_input_rate_hz: 500.0    # messages/s accepted per input topic (bursts: a tenth of it); 0 = no limit
    max_inference_failures: 10  # inference failing this many times in a row deactivates the node
    diagnostics_period_s: 1.0   # /diagnostics (diagnostic_msgs/DiagnosticArray) period; 0 = off
    streams: ['']               # skeletons served by one batched model call; [a, b] = topics under a/ and b/
    marker_namespace: motion_synth
    warning_throttle_s: 2.0     # at most one warning per kind of bad message per this many seconds
    # QoS
    seed_qos_depth: 1
    seed_qos_reliability: best_effort   # best_effort also accepts reliable publishers
    control_qos_depth: 10
    output_qos_depth: 10
    # topics (relative: a namespace or remapping moves them all)
    seed_pose_array_topic: seed/pose_array
    seed_joint_states_topic: seed/joint_states
    control_label_topic: control_label
    control_vector_topic: control_vector
    pose_array_topic: synthesized/pose_array
    joint_states_topic: synthesized/joint_states
    trajectory_topic: synthesized/trajectory
    markers_topic: synthesized/markers
