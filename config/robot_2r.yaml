# robot_2r defaults: Table 3.1 of the chapter. Scenario files in this folder override it.
# Parameters under /** reach every node (the arm's physical parameters are shared).
/**:
  ros__parameters:
    use_sim_time: true
    m1: 2.0          # kg, point mass at the middle of link 1
    m2: 2.0          # kg, point mass at the middle of link 2
    l1: 0.4          # m
    l2: 0.4          # m
    g: 9.80665       # m/s^2, along -y
    I1: 0.0          # kg m^2, link 1 inertia about its centre
    I2: 0.0          # kg m^2, link 2 inertia about its centre
    dt: 0.001        # s, the lockstep step (integration, control, contact sampling)
    wait_for_readers: false  # lockstep: pace to the slowest matched reader (robot-2r-sim --wait-for-readers)

plant:
  ros__parameters:
    substeps: 1                     # RK4 sub-steps per step
    duration: 10.0                  # s of simulated time; 0 runs until stopped
    initial_position: [0.0, 0.0]    # rad
    initial_velocity: [0.0, 0.0]    # rad/s
    friction: [0.0, 0.0, 0.0, 0.0]  # b (N m s/rad), 2x2 row-major; joints suffer -b qd
    torque_limit: [1000.0, 1000.0]  # N m per joint; commands are saturated to it
    use_contact: false              # wait for /contact/wrench each step
    publish_diagnostics: true       # with contact: J^T F on /plant/external_effort each step
    real_time_factor: 0.0           # 0: lockstep (default); > 0: free-running at that pace
    watchdog_timeout: 0.05          # s of wall time without a fresh command; free-running only
    watchdog_damping: 2.0           # N m s/rad; the watchdog holds gravity and brakes: tau = N(q) - c qd
    expect_nodes: []                # nodes to wait for before the first step; []: those the run needs
    start_timeout: 30.0             # s of wall time to wait for them
    stall_timeout: 10.0             # s of wall time without an answer in lockstep before failing; 0: forever
    summary_path: ''                # JSON run summary written on stop; '' none (robot-2r-sim sets it)

trajectory_generator:
  ros__parameters:
    ax: 0.3          # m
    ay: 0.1          # m
    f: 3.141592653589793  # rad/s
    bx: 0.0          # m
    by: 0.5          # m

impedance_controller:
  ros__parameters:
    stiffness: [600.0, 0.0, 0.0, 600.0]   # K (N/m), 2x2 row-major
    damping: [100.0, 0.0, 0.0, 100.0]     # D (N s/m), 2x2 row-major
    friction_estimate: [0.0, 0.0, 0.0, 0.0]  # b_hat (N m s/rad), 2x2 row-major
    publish_diagnostics: true              # F and the three torque terms each step

contact_emulator:
  ros__parameters:
    shape: half_plane             # half_plane | box | disk
    point: [-0.2, 0.0]            # m, a point on the half-plane's face
    normal: [1.0, 0.0]            # outward normal of the half-plane
    center: [-0.3, 0.5]           # m, box or disk centre
    half_extents: [0.1, 0.1]      # m, box
    radius: 0.1                   # m, disk
    stiffness: 10000.0            # N/m
    damping: 30.0                 # N s/m
    friction: 0.3                 # Coulomb mu
    slip_velocity: 0.001          # m/s, friction regularisation
    damping_depth: 0.001          # m, depth over which damping is ramped in
    publish_diagnostics: true     # penetration, distance, flag on /contact/state each step

arm_display:
  ros__parameters:
    display_rate: 30.0            # Hz of simulation time between arm markers (live)
    show_contact_force: false     # robot-2r-sim sets it with contact

bag_recorder:
  ros__parameters:
    bag_path: ''                  # folder of the bag; '' picks bags/run-<time>
    storage: mcap
    expected_steps: 0             # stop once every step topic holds this many; 0: until stopped
    topics: []                    # topics to record (others' as NAME:TYPE); []: the suite topics of the run
    run_config: ''                # JSON of the run configuration for the bag metadata (robot-2r-sim sets it)
