# plant_node parameters with their defaults (SPEC section 4, the paper's Table 1), one comment
# each: meaning, unit, allowed range. The ParamSpec tables in halfcar_plant/parameters.py are
# the source (tests/test_param_keys.py checks this file against them). Use it as a start:
#   ros2 run halfcar_plant plant_node --ros-args -r __ns:=/halfcar --params-file plant.yaml
# The key /**/plant_node applies in any namespace; duration is left to the run (-p duration:=S, or halfcar_composed --write-params): the
# node default 0 runs until stopped, which halfcar run refuses.

/**/plant_node:
  ros__parameters:
    # body mass M [kg]; the paper varies it over 450-550; a finite number in [100, 3000]
    sprung_mass: 500.0
    # body pitch inertia J [kg m^2]; a finite number in [50, 20000]
    pitch_inertia: 910.0
    # centre of mass to front axle [m]; a finite number in [0.2, 5]
    a: 1.5
    # centre of mass to rear axle [m]; a finite number in [0.2, 5]
    b: 1.5
    # suspension springs k_f1, k_r1 [N/m]; two finite numbers [front, rear], each in [100, 1e+07]
    suspension_stiffness: [10000.0, 10000.0]
    # suspension dampers b_f, b_r [N s/m]; two finite numbers [front, rear], each in [0, 1e+06]
    suspension_damping: [1000.0, 1000.0]
    # tyre springs k_f2, k_r2 [N/m]; two finite numbers [front, rear], each in [1000, 1e+08]
    tyre_stiffness: [100000.0, 100000.0]
    # wheel masses m_t1, m_t2 [kg]; paper range 27-33; two finite numbers [front, rear], each in [1,
    # 500]
    unsprung_mass: [30.0, 30.0]
    # suspension travel limit z_max of eq. (8) [m]; a finite number in [0.001, 1]
    deflection_limit: 0.1
    # actuator limit u_max of eq. (10) [N]; the plant clamps to it; a finite number in [0, 1e+06]
    force_limit: 2500.0
    # integration and publishing rate [Hz]; dt = 1/rate_hz; an integer in [100, 20000]
    rate_hz: 1000
    # lockstep: step when the command arrives, publish /clock; realtime: wall timer at rate_hz; one
    # of lockstep, realtime
    mode: lockstep
    # a command older than this [s, sim time] is replaced by u = 0 (the passive fail-safe); a finite
    # number in [0.001, 10]
    command_timeout: 0.02
    # wall time [s] between the warnings while the plant waits for the road sample or the command of
    # a step (it never steps without them); a finite number in [0.01, 60]
    lockstep_wait: 1.0
    # wall time [s] after which a step still waiting for its road sample or command ends the run
    # with exit status 1; 0 waits forever; a finite number in [0, 86400]
    lockstep_timeout: 30.0
    # realtime: the longest wall time [s] a due tick waits for the answer to the previous outputs
    # before it steps with the held command (a stale command); 0 keeps the schedule and never waits;
    # a finite number in [0, 10]
    realtime_hold: 0.1
    # before step 0, also wait until a recorder subscribes to every recorded topic; true or false
    wait_for_recorder: false
    # wall time between progress reports [s]; a finite number in [0.5, 3600]
    report_period: 5.0
