# Controller gains and options, one ROS node each (SPEC sections 4 and 8).
# The ParamSpec defaults in halfcar_controller/registry.py equal these values
# (tests/test_controllers.py checks it). Derivations: docs/controllers.md.

passive_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0

pid_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # the paper's kp (section 4) [1/s]; one set of gains for PID, iPID and MFAFLC
    kp: 18.1409
    # the paper's ki (section 4) [1/s^2]
    ki: 18.1413
    # the paper's kd (section 4) [-]; de/dt is the measured corner acceleration
    kd: 0.0021
    # ultra-local input gain alpha [m/s^2 per N]; 0.1 reproduces the paper's PID and iPID results (SPEC 8)
    alpha: 0.1
    # beyond the paper: follow the wheel near the travel limit; false = the paper-only law
    travel_protection: true
    # deflection [m] where travel protection starts: 70 % of the 0.1 m limit
    travel_start: 0.07
    # travel protection gain [1/s]: the excess deflection is taken back in about 1/rate = 50 ms
    travel_rate: 20.0

ipid_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # the paper's kp (section 4) [1/s]; one set of gains for PID, iPID and MFAFLC
    kp: 18.1409
    # the paper's ki (section 4) [1/s^2]
    ki: 18.1413
    # 0: the paper's iPI of eq. (12); a nonzero value gives the iPID form
    kd: 0.0
    # ultra-local input gain alpha [m/s^2 per N]; 0.1 reproduces the paper's PID and iPID results (SPEC 8)
    alpha: 0.1
    # ESO bandwidth w0 [rad/s]: 81 reproduces the paper's iPID number, 0.862 deg/s (SPEC 8 found ~80)
    eso_bandwidth: 81.0
    # beyond the paper: follow the wheel near the travel limit; false = the paper-only law
    travel_protection: true
    # deflection [m] where travel protection starts: 70 % of the 0.1 m limit
    travel_start: 0.07
    # travel protection gain [1/s]: the excess deflection is taken back in about 1/rate = 50 ms
    travel_rate: 20.0

mfaflc_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # ultra-local input gain alpha [m/s^2 per N]; 0.1 reproduces the paper's PID and iPID results (SPEC 8)
    alpha: 0.1
    # ESO bandwidth [rad/s]: 100; higher isolates the body more but excites wheel hop (tyre load binds)
    eso_bandwidth: 100.0
    # lambda of (19), 1 < lambda < 2: 1.5, a 45 deg phase lead of s at every frequency (1.4 was worse)
    fo_order: 1.5
    # k of (19) [s^0.5]: comfort grows with k and so does the tyre load (worst 0.955 of static at 1.0)
    fo_gain: 1.0
    # a of sig(e)^a: 1; a < 1 has an infinite gain at e = 0 and chatters at 1 kHz
    fo_exponent: 1.0
    # linear reaching gain eta1 [1/s] of (29): 3; 6 helps the sine road and costs bump pitch
    eta1: 3.0
    # robust gain eta2 [m/s^2] of (29): above the fuzzy approximation error, small enough not to chatter
    eta2: 0.2
    # phi [m/s]: sat(s/phi) replaces sgn(s) in (29); inside, eta2/phi adds a linear gain
    boundary_layer: 0.02
    # adaptation gain of (31) [1/s^2]: a 1 cm/s sliding error moves a consequent by 100 m/s^2 per s; 0 = fuzzy off
    gamma: 10000.0
    # projection bound [m/s^2]: fuzzy force < 2 theta_max / alpha = 60 N; 6 lifts a wheel (random road)
    theta_max: 3.0
    # e-modification nu [1/m]: theta decays at nu |s| while s is large; nothing is forgotten at rest
    e_modification: 10.0
    # outermost centre of x1, the washed-out int(e) [m]: the corner displacements of the paper's roads
    fuzzy_int_range: 0.01
    # washout rate of x1 [1/s]: x1 forgets displacements older than ~0.5 s (no position hold, no drift)
    fuzzy_washout: 2.0
    # outermost centre of x2 = e [m/s]: the corner velocities of the paper's roads
    fuzzy_err_range: 0.05
    # rule-base inputs: error (washed-out int e, e); suspension (deflection, its rate) earns
    # >= 10 % on every road at theta_max 12 but lifts the light car's wheel (docs/controllers.md)
    fuzzy_inputs: error
    # low-pass [Hz] on the suspension inputs; 0 = off (3 Hz keeps the tyre, loses the gain)
    fuzzy_input_hz: 0.0
    # Gaussian width / centre spacing: 0.5, neighbours cross at exp(-1/2) = 0.61
    fuzzy_sigma_ratio: 0.5
    # band limit [Hz] of the fractional differentiator; without it k > 0.5 chatters at 1 kHz
    fo_filter_hz: 50.0
    # short-memory window of the GL derivative [s]: 1 s = 1000 samples; error bound in docs
    gl_memory: 1.0
    # beyond the paper: follow the wheel near the travel limit; false = the paper-only law
    travel_protection: true
    # deflection [m] where travel protection starts: 70 % of the 0.1 m limit
    travel_start: 0.07
    # travel protection gain [1/s]: the excess deflection is taken back in about 1/rate = 50 ms
    travel_rate: 20.0

skyhook_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # skyhook c_sky [N s/m]: u = -c_sky y (body corner velocity); 0.63 of a body corner's critical damping
    sky_damping: 2000.0
    # true: a controllable damper only (u d' <= 0, coefficient in [damping_min, damping_max])
    semi_active: false
    # semi-active damper's least coefficient [N s/m], in parallel with the passive damper
    damping_min: 0.0
    # semi-active damper's largest coefficient [N s/m]
    damping_max: 3000.0

groundhook_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # groundhook c_gnd [N s/m]: u = +c_gnd (y - d'), the wheel velocity; 0.28 of the wheel's critical damping
    ground_damping: 1000.0
    # true: a controllable damper only (u d' <= 0, coefficient in [damping_min, damping_max])
    semi_active: false
    # semi-active damper's least coefficient [N s/m], in parallel with the passive damper
    damping_min: 0.0
    # semi-active damper's largest coefficient [N s/m]
    damping_max: 3000.0

hybrid_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # skyhook share c_sky [N s/m] on the body corner velocity
    sky_damping: 2000.0
    # groundhook share c_gnd [N s/m] on the wheel velocity
    ground_damping: 500.0
    # true: a controllable damper only (u d' <= 0, coefficient in [damping_min, damping_max])
    semi_active: false
    # semi-active damper's least coefficient [N s/m], in parallel with the passive damper
    damping_min: 0.0
    # semi-active damper's largest coefficient [N s/m]
    damping_max: 3000.0

lqr_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # weight on zc''^2 [s^4/m^2]: Bryson's rule, 1 m/s^2 acceptable
    heave_weight: 1.0
    # weight on theta''^2 [s^4/rad^2]: Bryson's rule, 1 rad/s^2 acceptable
    pitch_weight: 1.0
    # weight on each deflection^2 [1/m^2]: Bryson's rule, the 0.1 m travel limit
    travel_weight: 100.0
    # weight on each tyre deflection^2 [1/m^2]: Bryson's rule, 0.025 m (the static tyre deflection: lift-off)
    tyre_weight: 1600.0
    # weight on each force^2 [1/N^2]: Bryson's rule, the 2500 N force limit
    force_weight: 1.6e-07

lqg_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # weight on zc''^2 [s^4/m^2]: Bryson's rule, 1 m/s^2 acceptable (LQR's)
    heave_weight: 1.0
    # weight on theta''^2 [s^4/rad^2]: Bryson's rule, 1 rad/s^2 acceptable
    pitch_weight: 1.0
    # weight on each deflection^2 [1/m^2]: Bryson's rule, the 0.1 m travel limit
    travel_weight: 100.0
    # weight on each tyre deflection^2 [1/m^2]: Bryson's rule, 0.025 m (the static tyre deflection: lift-off)
    tyre_weight: 1600.0
    # weight on each force^2 [1/N^2]: Bryson's rule, the 2500 N force limit
    force_weight: 1.6e-07
    # Kalman process noise: std of each road height per 1 ms sample [m] (class D at 5 m/s: 1.4 mm)
    road_sigma: 0.001
    # Kalman sensor noise std of the corner velocities [m/s]
    velocity_sigma: 0.001
    # Kalman sensor noise std of the corner accelerations [m/s^2]
    acceleration_sigma: 0.01
    # Kalman sensor noise std of the deflections [m]
    deflection_sigma: 0.0001
    # Kalman sensor noise std of the deflection rates [m/s]
    deflection_rate_sigma: 0.001

hinf_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # comfort: weight on the heave acceleration below 8 Hz [s^2/m] (docs/controllers.md, H-infinity)
    heave_weight: 1.0
    # comfort: weight on the pitch acceleration below 8 Hz [s^2/rad]
    pitch_weight: 1.0
    # road holding: weight on each tyre deflection below 20 Hz [1/m]; 20 = 1 per 5 cm
    tyre_weight: 20.0
    # travel: weight on each suspension deflection [1/m]; 10 = 1 per 10 cm (the limit)
    travel_weight: 10.0
    # actuator: weight on each force below its bandwidth [1/N]; 4e-4 = 1 per 2500 N (the limit)
    force_weight: 0.0004
    # actuator bandwidth [Hz]: forces above it cost up to 100 times more
    actuator_hz: 5.0

mpc_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; a hard constraint of the QP
    force_limit: 2500.0
    # stage weight on the heave acceleration^2 [s^4/m^2]: the LQR's cost (docs/controllers.md, Preview MPC)
    heave_weight: 1.0
    # stage weight on the pitch acceleration^2 [s^4/rad^2]
    pitch_weight: 1.0
    # stage weight on each suspension deflection^2 [1/m^2]
    travel_weight: 100.0
    # stage weight on each tyre deflection^2 [1/m^2]
    tyre_weight: 1600.0
    # stage weight on each force^2 [1/N^2]
    force_weight: 1.6e-07
    # soft travel constraint on the prediction [m]: 80 % of the 0.1 m limit
    travel_limit: 0.08
    # soft tyre-load constraint on the prediction: dynamic load within 60 % of the static
    # (0.9 let the front wheel lift on the bump: 1.03; the front meets it unannounced)
    tyre_load_ratio: 0.6
    # cost of a constraint's slack, linear and quadratic [per unit of the limit]
    slack_weight: 10000.0
    # horizon N [MPC steps]: 20 x 10 ms = 0.2 s, the rear wheel's preview at 15 m/s
    horizon: 20
    # plant steps between solves, the force held between: 10 = 100 Hz (a solve does not fit 1 ms)
    hold_steps: 10
    # the rear wheel's road from the front wheel's, one wheelbase / speed later
    preview: true
    # vehicle speed [m/s]; a run takes road_node.speed
    speed: 15.0
    # axle distance of the preview delay [m]; a run takes road_node.wheelbase
    wheelbase: 3.0
    # estimator: ISO 8608 Gq(n0) of the expected road [m^3]: class D
    road_gq: 0.001024
    # estimator: noise std of the corner velocities [m/s]
    velocity_sigma: 0.001
    # estimator: noise std of the corner accelerations [m/s^2]
    acceleration_sigma: 0.01
    # estimator: noise std of the deflections [m]
    deflection_sigma: 0.0001
    # estimator: noise std of the deflection rates [m/s]
    deflection_rate_sigma: 0.001

policy_node:
  ros__parameters:
    # actuator limit u_max of eq. (10) and Table 1 [N]; every controller saturates here itself
    force_limit: 2500.0
    # policy .npz (linear or small tanh MLP on the normalised measurement, docs/gym.md); empty = the committed linear_v0
    policy_file: ''
