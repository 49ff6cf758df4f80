suite: halfcar-suite
version: 1
description: 'The halfcar benchmark suite, version 1 (docs/suite.md). Frozen: a change is a new version.'
cases:
- name: paper_bump
  family: paper
  road: {profile: bump, speed: 15.0}
  duration: 3.0
  bump: true
- name: paper_sine
  family: paper
  road: {profile: sine, speed: 15.0}
  duration: 10.0
  steady_state_from: 5.0
- name: paper_random
  family: paper
  road: {profile: random, speed: 5.0, iso_class: D, seed: 1}
  duration: 20.0
- name: iso_A_5mps
  family: iso8608
  road: {profile: random, iso_class: A, speed: 5.0, seed: 101}
  duration: 600.0
- name: iso_A_15mps
  family: iso8608
  road: {profile: random, iso_class: A, speed: 15.0, seed: 102}
  duration: 600.0
- name: iso_A_30mps
  family: iso8608
  road: {profile: random, iso_class: A, speed: 30.0, seed: 103}
  duration: 600.0
- name: iso_B_5mps
  family: iso8608
  road: {profile: random, iso_class: B, speed: 5.0, seed: 104}
  duration: 600.0
- name: iso_B_15mps
  family: iso8608
  road: {profile: random, iso_class: B, speed: 15.0, seed: 105}
  duration: 600.0
- name: iso_B_30mps
  family: iso8608
  road: {profile: random, iso_class: B, speed: 30.0, seed: 106}
  duration: 600.0
- name: iso_C_5mps
  family: iso8608
  road: {profile: random, iso_class: C, speed: 5.0, seed: 107}
  duration: 600.0
- name: iso_C_15mps
  family: iso8608
  road: {profile: random, iso_class: C, speed: 15.0, seed: 108}
  duration: 600.0
- name: iso_C_30mps
  family: iso8608
  road: {profile: random, iso_class: C, speed: 30.0, seed: 109}
  duration: 600.0
- name: iso_D_5mps
  family: iso8608
  road: {profile: random, iso_class: D, speed: 5.0, seed: 110}
  duration: 600.0
- name: iso_D_15mps
  family: iso8608
  road: {profile: random, iso_class: D, speed: 15.0, seed: 111}
  duration: 600.0
- name: iso_D_30mps
  family: iso8608
  road: {profile: random, iso_class: D, speed: 30.0, seed: 112}
  duration: 600.0
- name: iso_E_5mps
  family: iso8608
  road: {profile: random, iso_class: E, speed: 5.0, seed: 113}
  duration: 600.0
- name: iso_E_15mps
  family: iso8608
  road: {profile: random, iso_class: E, speed: 15.0, seed: 114}
  duration: 600.0
- name: iso_E_30mps
  family: iso8608
  road: {profile: random, iso_class: E, speed: 30.0, seed: 115}
  duration: 600.0
- name: pothole
  family: shapes
  road: {profile: bump, speed: 10.0, bump_height: -0.04, bump_length: 1.0}
  duration: 3.0
  bump: true
- name: resonance_heave
  family: shapes
  road: {profile: sine, speed: 15.0, sine_frequency: 0.95974}
  duration: 10.0
  steady_state_from: 5.0
- name: resonance_pitch
  family: shapes
  road: {profile: sine, speed: 15.0, sine_frequency: 1.06711}
  duration: 10.0
  steady_state_from: 5.0
- name: resonance_wheel_hop
  family: shapes
  road: {profile: sine, speed: 15.0, sine_frequency: 9.188815}
  duration: 10.0
  steady_state_from: 5.0
- name: car1_M450_mt27_bump
  family: cars
  road: {profile: bump, speed: 15.0}
  duration: 3.0
  plant:
    sprung_mass: 450.0
    unsprung_mass: &id001 [27.0, 27.0]
  bump: true
- name: car1_M450_mt27_sine
  family: cars
  road: {profile: sine, speed: 15.0}
  duration: 10.0
  plant:
    sprung_mass: 450.0
    unsprung_mass: *id001
  steady_state_from: 5.0
- name: car1_M450_mt27_pothole
  family: cars
  road: {profile: bump, speed: 10.0, bump_height: -0.04, bump_length: 1.0}
  duration: 3.0
  plant:
    sprung_mass: 450.0
    unsprung_mass: *id001
  bump: true
- name: car1_M450_mt27_random_long
  family: cars
  road: {profile: random, speed: 5.0, iso_class: D, seed: 1}
  duration: 600.0
  plant:
    sprung_mass: 450.0
    unsprung_mass: *id001
- name: car2_M450_mt33_bump
  family: cars
  road: {profile: bump, speed: 15.0}
  duration: 3.0
  plant:
    sprung_mass: 450.0
    unsprung_mass: &id002 [33.0, 33.0]
  bump: true
- name: car2_M450_mt33_sine
  family: cars
  road: {profile: sine, speed: 15.0}
  duration: 10.0
  plant:
    sprung_mass: 450.0
    unsprung_mass: *id002
  steady_state_from: 5.0
- name: car2_M450_mt33_pothole
  family: cars
  road: {profile: bump, speed: 10.0, bump_height: -0.04, bump_length: 1.0}
  duration: 3.0
  plant:
    sprung_mass: 450.0
    unsprung_mass: *id002
  bump: true
- name: car2_M450_mt33_random_long
  family: cars
  road: {profile: random, speed: 5.0, iso_class: D, seed: 1}
  duration: 600.0
  plant:
    sprung_mass: 450.0
    unsprung_mass: *id002
- name: car3_M500_mt27_bump
  family: cars
  road: {profile: bump, speed: 15.0}
  duration: 3.0
  plant:
    sprung_mass: 500.0
    unsprung_mass: &id003 [27.0, 27.0]
  bump: true
- name: car3_M500_mt27_sine
  family: cars
  road: {profile: sine, speed: 15.0}
  duration: 10.0
  plant:
    sprung_mass: 500.0
    unsprung_mass: *id003
  steady_state_from: 5.0
- name: car3_M500_mt27_pothole
  family: cars
  road: {profile: bump, speed: 10.0, bump_height: -0.04, bump_length: 1.0}
  duration: 3.0
  plant:
    sprung_mass: 500.0
    unsprung_mass: *id003
  bump: true
- name: car3_M500_mt27_random_long
  family: cars
  road: {profile: random, speed: 5.0, iso_class: D, seed: 1}
  duration: 600.0
  plant:
    sprung_mass: 500.0
    unsprung_mass: *id003
- name: car4_M500_mt33_bump
  family: cars
  road: {profile: bump, speed: 15.0}
  duration: 3.0
  plant:
    sprung_mass: 500.0
    unsprung_mass: &id004 [33.0, 33.0]
  bump: true
- name: car4_M500_mt33_sine
  family: cars
  road: {profile: sine, speed: 15.0}
  duration: 10.0
  plant:
    sprung_mass: 500.0
    unsprung_mass: *id004
  steady_state_from: 5.0
- name: car4_M500_mt33_pothole
  family: cars
  road: {profile: bump, speed: 10.0, bump_height: -0.04, bump_length: 1.0}
  duration: 3.0
  plant:
    sprung_mass: 500.0
    unsprung_mass: *id004
  bump: true
- name: car4_M500_mt33_random_long
  family: cars
  road: {profile: random, speed: 5.0, iso_class: D, seed: 1}
  duration: 600.0
  plant:
    sprung_mass: 500.0
    unsprung_mass: *id004
- name: car5_M550_mt27_bump
  family: cars
  road: {profile: bump, speed: 15.0}
  duration: 3.0
  plant:
    sprung_mass: 550.0
    unsprung_mass: &id005 [27.0, 27.0]
  bump: true
- name: car5_M550_mt27_sine
  family: cars
  road: {profile: sine, speed: 15.0}
  duration: 10.0
  plant:
    sprung_mass: 550.0
    unsprung_mass: *id005
  steady_state_from: 5.0
- name: car5_M550_mt27_pothole
  family: cars
  road: {profile: bump, speed: 10.0, bump_height: -0.04, bump_length: 1.0}
  duration: 3.0
  plant:
    sprung_mass: 550.0
    unsprung_mass: *id005
  bump: true
- name: car5_M550_mt27_random_long
  family: cars
  road: {profile: random, speed: 5.0, iso_class: D, seed: 1}
  duration: 600.0
  plant:
    sprung_mass: 550.0
    unsprung_mass: *id005
- name: car6_M550_mt33_bump
  family: cars
  road: {profile: bump, speed: 15.0}
  duration: 3.0
  plant:
    sprung_mass: 550.0
    unsprung_mass: &id006 [33.0, 33.0]
  bump: true
- name: car6_M550_mt33_sine
  family: cars
  road: {profile: sine, speed: 15.0}
  duration: 10.0
  plant:
    sprung_mass: 550.0
    unsprung_mass: *id006
  steady_state_from: 5.0
- name: car6_M550_mt33_pothole
  family: cars
  road: {profile: bump, speed: 10.0, bump_height: -0.04, bump_length: 1.0}
  duration: 3.0
  plant:
    sprung_mass: 550.0
    unsprung_mass: *id006
  bump: true
- name: car6_M550_mt33_random_long
  family: cars
  road: {profile: random, speed: 5.0, iso_class: D, seed: 1}
  duration: 600.0
  plant:
    sprung_mass: 550.0
    unsprung_mass: *id006
- name: fr_heave_0.500hz
  family: frequency
  road: {profile: sine, speed: 1.5, sine_amplitude: 0.002, sine_frequency: 0.5}
  duration: 14.0
  steady_state_from: 6.0
  tone_hz: 0.5
  tone_input: heave
- name: fr_heave_0.614hz
  family: frequency
  road: {profile: sine, speed: 1.842939, sine_amplitude: 0.002, sine_frequency: 0.614313}
  duration: 12.14
  steady_state_from: 5.628
  tone_hz: 0.614313
  tone_input: heave
- name: fr_heave_0.755hz
  family: frequency
  road: {profile: sine, speed: 2.26428, sine_amplitude: 0.002, sine_frequency: 0.75476}
  duration: 10.625
  steady_state_from: 5.325
  tone_hz: 0.75476
  tone_input: heave
- name: fr_heave_0.927hz
  family: frequency
  road: {profile: sine, speed: 2.781951, sine_amplitude: 0.002, sine_frequency: 0.927317}
  duration: 9.393
  steady_state_from: 5.079
  tone_hz: 0.927317
  tone_input: heave
- name: fr_heave_0.960hz
  family: frequency
  road: {profile: sine, speed: 2.87922, sine_amplitude: 0.002, sine_frequency: 0.95974}
  duration: 9.21
  steady_state_from: 5.042
  tone_hz: 0.95974
  tone_input: heave
- name: fr_heave_1.139hz
  family: frequency
  road: {profile: sine, speed: 3.417978, sine_amplitude: 0.002, sine_frequency: 1.139326}
  duration: 8.389
  steady_state_from: 4.878
  tone_hz: 1.139326
  tone_input: heave
- name: fr_heave_1.400hz
  family: frequency
  road: {profile: sine, speed: 4.199412, sine_amplitude: 0.002, sine_frequency: 1.399804}
  duration: 7.573
  steady_state_from: 4.715
  tone_hz: 1.399804
  tone_input: heave
- name: fr_heave_1.720hz
  family: frequency
  road: {profile: sine, speed: 5.159505, sine_amplitude: 0.002, sine_frequency: 1.719835}
  duration: 6.908
  steady_state_from: 4.582
  tone_hz: 1.719835
  tone_input: heave
- name: fr_heave_2.113hz
  family: frequency
  road: {profile: sine, speed: 6.339099, sine_amplitude: 0.002, sine_frequency: 2.113033}
  duration: 6.841
  steady_state_from: 4.474
  tone_hz: 2.113033
  tone_input: heave
- name: fr_heave_2.596hz
  family: frequency
  road: {profile: sine, speed: 7.788378, sine_amplitude: 0.002, sine_frequency: 2.596126}
  duration: 6.698
  steady_state_from: 4.386
  tone_hz: 2.596126
  tone_input: heave
- name: fr_heave_3.008hz
  family: frequency
  road: {profile: sine, speed: 9.023238, sine_amplitude: 0.002, sine_frequency: 3.007746}
  duration: 6.661
  steady_state_from: 4.333
  tone_hz: 3.007746
  tone_input: heave
- name: fr_heave_3.190hz
  family: frequency
  road: {profile: sine, speed: 9.568998, sine_amplitude: 0.002, sine_frequency: 3.189666}
  duration: 6.509
  steady_state_from: 4.314
  tone_hz: 3.189666
  tone_input: heave
- name: fr_heave_3.919hz
  family: frequency
  road: {profile: sine, speed: 11.756715, sine_amplitude: 0.002, sine_frequency: 3.918905}
  duration: 6.298
  steady_state_from: 4.256
  tone_hz: 3.918905
  tone_input: heave
- name: fr_heave_4.815hz
  family: frequency
  road: {profile: sine, speed: 14.444598, sine_amplitude: 0.002, sine_frequency: 4.814866}
  duration: 6.285
  steady_state_from: 4.208
  tone_hz: 4.814866
  tone_input: heave
- name: fr_heave_5.916hz
  family: frequency
  road: {profile: sine, speed: 17.747001, sine_amplitude: 0.002, sine_frequency: 5.915667}
  duration: 6.199
  steady_state_from: 4.17
  tone_hz: 5.915667
  tone_input: heave
- name: fr_heave_7.268hz
  family: frequency
  road: {profile: sine, speed: 21.804414, sine_amplitude: 0.002, sine_frequency: 7.268138}
  duration: 6.202
  steady_state_from: 4.138
  tone_hz: 7.268138
  tone_input: heave
- name: fr_heave_8.930hz
  family: frequency
  road: {profile: sine, speed: 26.789457, sine_amplitude: 0.002, sine_frequency: 8.929819}
  duration: 6.128
  steady_state_from: 4.112
  tone_hz: 8.929819
  tone_input: heave
- name: fr_heave_9.189hz
  family: frequency
  road: {profile: sine, speed: 27.566445, sine_amplitude: 0.002, sine_frequency: 9.188815}
  duration: 6.177
  steady_state_from: 4.109
  tone_hz: 9.188815
  tone_input: heave
- name: fr_heave_10.971hz
  family: frequency
  road: {profile: sine, speed: 32.914206, sine_amplitude: 0.002, sine_frequency: 10.971402}
  duration: 6.098
  steady_state_from: 4.092
  tone_hz: 10.971402
  tone_input: heave
- name: fr_heave_13.480hz
  family: frequency
  road: {profile: sine, speed: 40.439226, sine_amplitude: 0.002, sine_frequency: 13.479742}
  duration: 6.079
  steady_state_from: 4.075
  tone_hz: 13.479742
  tone_input: heave
- name: fr_heave_16.562hz
  family: frequency
  road: {profile: sine, speed: 49.684659, sine_amplitude: 0.002, sine_frequency: 16.561553}
  duration: 6.114
  steady_state_from: 4.061
  tone_hz: 16.561553
  tone_input: heave
- name: fr_heave_20.348hz
  family: frequency
  road: {profile: sine, speed: 30.521916, sine_amplitude: 0.002, sine_frequency: 20.347944}
  duration: 6.114
  steady_state_from: 4.099
  tone_hz: 20.347944
  tone_input: heave
- name: fr_heave_25.000hz
  family: frequency
  road: {profile: sine, speed: 37.5, sine_amplitude: 0.002, sine_frequency: 25.0}
  duration: 6.08
  steady_state_from: 4.08
  tone_hz: 25.0
  tone_input: heave
- name: fr_pitch_0.500hz
  family: frequency
  road: {profile: sine, speed: 3.0, sine_amplitude: 0.002, sine_frequency: 0.5}
  duration: 13.0
  steady_state_from: 5.0
  tone_hz: 0.5
  tone_input: pitch
- name: fr_pitch_0.614hz
  family: frequency
  road: {profile: sine, speed: 3.685878, sine_amplitude: 0.002, sine_frequency: 0.614313}
  duration: 11.326
  steady_state_from: 4.814
  tone_hz: 0.614313
  tone_input: pitch
- name: fr_pitch_0.755hz
  family: frequency
  road: {profile: sine, speed: 4.52856, sine_amplitude: 0.002, sine_frequency: 0.75476}
  duration: 9.963
  steady_state_from: 4.663
  tone_hz: 0.75476
  tone_input: pitch
- name: fr_pitch_0.927hz
  family: frequency
  road: {profile: sine, speed: 5.563902, sine_amplitude: 0.002, sine_frequency: 0.927317}
  duration: 8.854
  steady_state_from: 4.54
  tone_hz: 0.927317
  tone_input: pitch
- name: fr_pitch_1.067hz
  family: frequency
  road: {profile: sine, speed: 6.40266, sine_amplitude: 0.002, sine_frequency: 1.06711}
  duration: 8.218
  steady_state_from: 4.469
  tone_hz: 1.06711
  tone_input: pitch
- name: fr_pitch_1.139hz
  family: frequency
  road: {profile: sine, speed: 6.835956, sine_amplitude: 0.002, sine_frequency: 1.139326}
  duration: 7.95
  steady_state_from: 4.439
  tone_hz: 1.139326
  tone_input: pitch
- name: fr_pitch_1.400hz
  family: frequency
  road: {profile: sine, speed: 8.398824, sine_amplitude: 0.002, sine_frequency: 1.399804}
  duration: 7.216
  steady_state_from: 4.358
  tone_hz: 1.399804
  tone_input: pitch
- name: fr_pitch_1.720hz
  family: frequency
  road: {profile: sine, speed: 10.31901, sine_amplitude: 0.002, sine_frequency: 1.719835}
  duration: 6.617
  steady_state_from: 4.291
  tone_hz: 1.719835
  tone_input: pitch
- name: fr_pitch_2.113hz
  family: frequency
  road: {profile: sine, speed: 12.678198, sine_amplitude: 0.002, sine_frequency: 2.113033}
  duration: 6.604
  steady_state_from: 4.237
  tone_hz: 2.113033
  tone_input: pitch
- name: fr_pitch_2.596hz
  family: frequency
  road: {profile: sine, speed: 15.576756, sine_amplitude: 0.002, sine_frequency: 2.596126}
  duration: 6.505
  steady_state_from: 4.193
  tone_hz: 2.596126
  tone_input: pitch
- name: fr_pitch_3.190hz
  family: frequency
  road: {profile: sine, speed: 19.137996, sine_amplitude: 0.002, sine_frequency: 3.189666}
  duration: 6.352
  steady_state_from: 4.157
  tone_hz: 3.189666
  tone_input: pitch
- name: fr_pitch_3.303hz
  family: frequency
  road: {profile: sine, speed: 19.816158, sine_amplitude: 0.002, sine_frequency: 3.302693}
  duration: 6.272
  steady_state_from: 4.152
  tone_hz: 3.302693
  tone_input: pitch
- name: fr_pitch_3.919hz
  family: frequency
  road: {profile: sine, speed: 23.51343, sine_amplitude: 0.002, sine_frequency: 3.918905}
  duration: 6.17
  steady_state_from: 4.128
  tone_hz: 3.918905
  tone_input: pitch
- name: fr_pitch_4.815hz
  family: frequency
  road: {profile: sine, speed: 28.889196, sine_amplitude: 0.002, sine_frequency: 4.814866}
  duration: 6.181
  steady_state_from: 4.104
  tone_hz: 4.814866
  tone_input: pitch
- name: fr_pitch_5.916hz
  family: frequency
  road: {profile: sine, speed: 35.494002, sine_amplitude: 0.002, sine_frequency: 5.915667}
  duration: 6.114
  steady_state_from: 4.085
  tone_hz: 5.915667
  tone_input: pitch
- name: fr_pitch_7.268hz
  family: frequency
  road: {profile: sine, speed: 43.608828, sine_amplitude: 0.002, sine_frequency: 7.268138}
  duration: 6.133
  steady_state_from: 4.069
  tone_hz: 7.268138
  tone_input: pitch
- name: fr_pitch_8.930hz
  family: frequency
  road: {profile: sine, speed: 53.578914, sine_amplitude: 0.002, sine_frequency: 8.929819}
  duration: 6.072
  steady_state_from: 4.056
  tone_hz: 8.929819
  tone_input: pitch
- name: fr_pitch_9.189hz
  family: frequency
  road: {profile: sine, speed: 55.13289, sine_amplitude: 0.002, sine_frequency: 9.188815}
  duration: 6.123
  steady_state_from: 4.055
  tone_hz: 9.188815
  tone_input: pitch
- name: fr_pitch_10.971hz
  family: frequency
  road: {profile: sine, speed: 21.942804, sine_amplitude: 0.002, sine_frequency: 10.971402}
  duration: 6.143
  steady_state_from: 4.137
  tone_hz: 10.971402
  tone_input: pitch
- name: fr_pitch_13.480hz
  family: frequency
  road: {profile: sine, speed: 26.959484, sine_amplitude: 0.002, sine_frequency: 13.479742}
  duration: 6.116
  steady_state_from: 4.112
  tone_hz: 13.479742
  tone_input: pitch
- name: fr_pitch_16.562hz
  family: frequency
  road: {profile: sine, speed: 33.123106, sine_amplitude: 0.002, sine_frequency: 16.561553}
  duration: 6.144
  steady_state_from: 4.091
  tone_hz: 16.561553
  tone_input: pitch
- name: fr_pitch_20.348hz
  family: frequency
  road: {profile: sine, speed: 40.695888, sine_amplitude: 0.002, sine_frequency: 20.347944}
  duration: 6.089
  steady_state_from: 4.074
  tone_hz: 20.347944
  tone_input: pitch
- name: fr_pitch_25.000hz
  family: frequency
  road: {profile: sine, speed: 50.0, sine_amplitude: 0.002, sine_frequency: 25.0}
  duration: 6.06
  steady_state_from: 4.06
  tone_hz: 25.0
  tone_input: pitch
