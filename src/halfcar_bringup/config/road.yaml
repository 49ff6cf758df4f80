# road_node parameters with their defaults (SPEC section 4), one comment each: meaning, unit,
# allowed range. The ParamSpec tables in road_profile/parameters.py are the source
# (tests/test_param_keys.py checks this file against them). mode and rate_hz must equal the
# plant's. The key /**/road_node applies in any namespace; duration is left to the run (-p duration:=S, or halfcar_composed --write-params): the
# node default 0 runs until stopped, which halfcar run refuses.

/**/road_node:
  ros__parameters:
    # road profile [no unit]: bump (eq. 34), sine (eq. 35) or random (ISO 8608, eq. 36); one of
    # bump, sine, random
    profile: sine
    # vehicle speed V [m/s]; the front wheel is at s = V t; a finite number in [0.5, 60]
    speed: 15.0
    # axle distance a + b [m]; the rear wheel is at s = V t - wheelbase; a finite number in [0.4,
    # 10]
    wheelbase: 3.0
    # bump height H of eq. (34) [m]; negative gives a pothole; a finite number in [-0.5, 0.5]
    bump_height: 0.05
    # bump length l of eq. (34) along the road [m]; a finite number in [0.1, 100]
    bump_length: 3.0
    # sine road amplitude A of eq. (35) [m]; a finite number in [0, 0.2]
    sine_amplitude: 0.006
    # sine road frequency f under a wheel [Hz]; spatial wavelength V/f [m]; a finite number in [0,
    # 100]
    sine_frequency: 1.0
    # ISO 8608 class of the random road [no unit], A (smoothest) to H; Gd(0.1 cycle/m) = 16e-6 * 4^k
    # [m^3] for the k-th class; one of A, B, C, D, E, F, G, H
    iso_class: D
    # seed of the random road [integer, no unit]; the same seed gives the same road; an integer in
    # [0, 2.14748e+09]
    seed: 1
    # integration and publishing rate [Hz]; dt = 1/rate_hz; an integer in [100, 20000]
    rate_hz: 1000
    # lockstep: step when the command arrives, publish /clock; realtime: wall timer at rate_hz; one
    # of lockstep, realtime
    mode: lockstep
