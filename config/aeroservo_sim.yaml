# Parameters of the aeroservo_sim node graph (ros__parameters form, keyed by node name).
# ros2 launch aeroservo_sim aeroservo_sim.launch.py params:=<this file>
# aeroservo-sim run --params <this file>
# The keys match the nodes in any namespace (/**/plant_node); the values are the defaults
# the nodes declare (aeroservo_sim.runtime.parameters; test_defaults checks that they agree).
/**/plant_node:
  ros__parameters:
    model: ""                      # model file; empty: the installed conner_freeplay.yaml
    database: ""                   # run-time database (.npz); empty: ~/.cache/aeroservo_sim/
    database_overwrite: false      # true: replace a file holding another model's database
    database_strict: false         # true: use the file as is (refuse a stale one, never write)
    dt: 0.001                      # s
    speed: 0.0                     # m/s, 0: the model's flight.speed; changeable at run time
    mode: lockstep                 # realtime | lockstep | freerun
    switching: event               # event | step
    backend: auto                  # auto | numpy | compiled (numba step, ~3x faster)
    initial: ["model"]             # "model" (the model's initial), "rest", or NAME=VALUE [m, rad]
    trim: ""                       # a trim case of the model (e.g. -1g); "": none
    trim_source: computed          # computed | deck (the case's stored vector)
    duration: 0.0                  # s of sim time, 0: until stopped
    schedule: ''                   # run-time changes: '5:speed=20 3:pause 2:4:speed=10:20' or a file
    publish_state: false
    named_topics: false            # also sensor_msgs/JointState (names, stamps) on *_named topics
    lifecycle: false               # true: a managed node (configure, activate, ...)
    status_period: 0.5             # s (wall)
    command_timeout: 1.0           # s (wall), lockstep
    timeout_policy: hold           # hold | stop
    max_timeouts: 10               # timeouts in a row that end the run (state timeout); 0: never
    lockstep_reliability: reliable # reliable | best_effort (faster; tagged resends)
    wait_for_readers: ["recorder_node"]  # lockstep: wait for these readers' acknowledgements
    reader_ack_window: 400         # steps between those waits (history 1000)
    reader_ack_timeout: 10.0       # s (wall), longest wait; then the plant gives up waiting
    resend_timeout: 0.02           # s (wall), lockstep resend of the tagged sensors
    stale_command_timeout: 0.05    # s (wall), realtime
    realtime_timing: thread        # thread (sleeps to absolute deadlines) | timer (rclpy timer)
    overrun_policy: catch_up       # realtime after a late wake-up: catch_up (run the steps owed) | skip
    catch_up_limit: 200            # most steps run in one wake-up; beyond: dropped, counted missed
    run_id: ""                     # aeroservo-sim run sets it; "": the plant makes one
    safe_command: [0.0]
    command_limit: 0.0             # the controller's |u| limit, for the time at the limit (run sets it)
    start_paused: false
    cpus: ""                       # taskset -c list for the process, e.g. "1"; "": unchanged
    realtime_priority: 0           # 1..99: SCHED_FIFO (needs CAP_SYS_NICE); 0: normal
/**/controller_node:
  ros__parameters:
    controller: zero               # zero | controller YAML file | module:Class
    mode: lockstep
    run_id: ""                     # "": follow the first plant heard
    cpus: ""                       # lockstep: the plant's CPU list runs the pair fastest
    realtime_priority: 0
/**/disturbance_node:
  ros__parameters:
    delivery: schedule             # schedule (the plant evaluates them: deterministic) | stream
    speed: 0.0                     # m/s, 0: the plant's (plant_info)
    gust_amplitude: 0.0            # m/s, 0: no gust
    gust_length: 6.35              # m
    gust_delay: 1.0                # s
    turbulence: none               # none | dryden | von_karman
    turbulence_intensity: 0.1      # m/s
    turbulence_scale: 50.0         # m
    seed: 0
    pilot_shape: none              # none | step | doublet | sine | chirp | one_cycle
    pilot_channel: 0
    pilot_amplitude: 0.0
    pilot_start: 0.0
    pilot_duration: 1.0
    pilot_frequency: 1.0
    pilot_frequency_end: 10.0
    dt: 0.001                      # s, turbulence sample time
    rate: 1000.0                   # Hz, publish rate when there is no /clock
    run_id: ""                     # "": follow the first plant heard
