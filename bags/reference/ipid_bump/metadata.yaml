rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    halfcar.controller: ipid
    halfcar.controller_parameters: '{"force_limit": 2500.0, "kp": 18.1409, "ki": 18.1413,
      "kd": 0.0, "alpha": 0.1, "eso_bandwidth": 81.0, "travel_protection": true, "travel_start":
      0.07, "travel_rate": 20.0}'
    halfcar.duration: '0.5'
    halfcar.fields: '{"version":1,"columns":["topic","type","array","joint","field","unit","meaning"],"rows":[["road/profile","sensor_msgs/msg/JointState","position","front","road","m","road
      height under the wheel: z01"],["road/profile","sensor_msgs/msg/JointState","position","rear","road","m","road
      height under the wheel: z02"],["road/profile","sensor_msgs/msg/JointState","velocity","front","road_rate","m/s","rate
      of the road height under the wheel: z01''"],["road/profile","sensor_msgs/msg/JointState","velocity","rear","road_rate","m/s","rate
      of the road height under the wheel: z02''"],["body/accel","geometry_msgs/msg/AccelStamped","accel.linear.z","","heave_acc","m/s^2","body
      heave acceleration at the centre of mass, positive up"],["body/accel","geometry_msgs/msg/AccelStamped","accel.angular.y","","pitch_acc","rad/s^2","body
      pitch acceleration, positive front up"],["body/corners","sensor_msgs/msg/JointState","position","front","corner_pos","m","body
      corner height, positive up: z1 (zc + a sin theta)"],["body/corners","sensor_msgs/msg/JointState","position","rear","corner_pos","m","body
      corner height, positive up: z2 (zc - b sin theta)"],["body/corners","sensor_msgs/msg/JointState","velocity","front","corner_vel","m/s","body
      corner velocity, the controllers'' measured output y: z1''"],["body/corners","sensor_msgs/msg/JointState","velocity","rear","corner_vel","m/s","body
      corner velocity, the controllers'' measured output y: z2''"],["body/corners","sensor_msgs/msg/JointState","effort","front","corner_acc","m/s^2","body
      corner acceleration: z1''''"],["body/corners","sensor_msgs/msg/JointState","effort","rear","corner_acc","m/s^2","body
      corner acceleration: z2''''"],["suspension/deflection","sensor_msgs/msg/JointState","position","front","deflection","m","suspension
      deflection, positive in extension: z1 - zf"],["suspension/deflection","sensor_msgs/msg/JointState","position","rear","deflection","m","suspension
      deflection, positive in extension: z2 - zr"],["suspension/deflection","sensor_msgs/msg/JointState","velocity","front","deflection_rate","m/s","suspension
      deflection rate: z1'' - zf''"],["suspension/deflection","sensor_msgs/msg/JointState","velocity","rear","deflection_rate","m/s","suspension
      deflection rate: z2'' - zr''"],["tyre/load","sensor_msgs/msg/JointState","position","front","tyre_deflection","m","tyre
      deflection: zf - z01"],["tyre/load","sensor_msgs/msg/JointState","position","rear","tyre_deflection","m","tyre
      deflection: zr - z02"],["tyre/load","sensor_msgs/msg/JointState","effort","front","tyre_load","N","dynamic
      tyre load, positive adds to the static load: kt (z01 - zf)"],["tyre/load","sensor_msgs/msg/JointState","effort","rear","tyre_load","N","dynamic
      tyre load, positive adds to the static load: kt (z02 - zr)"],["state","sensor_msgs/msg/JointState","position","heave","position","m","displacement
      from static equilibrium: zc body heave (up)"],["state","sensor_msgs/msg/JointState","position","pitch","position","rad","displacement
      from static equilibrium: theta body pitch (front up)"],["state","sensor_msgs/msg/JointState","position","wheel_front","position","m","displacement
      from static equilibrium: zf front wheel (up)"],["state","sensor_msgs/msg/JointState","position","wheel_rear","position","m","displacement
      from static equilibrium: zr rear wheel (up)"],["state","sensor_msgs/msg/JointState","velocity","heave","velocity","m/s","rate
      of the displacement: zc'' heave rate"],["state","sensor_msgs/msg/JointState","velocity","pitch","velocity","rad/s","rate
      of the displacement: theta'' pitch rate"],["state","sensor_msgs/msg/JointState","velocity","wheel_front","velocity","m/s","rate
      of the displacement: zf'' front wheel rate"],["state","sensor_msgs/msg/JointState","velocity","wheel_rear","velocity","m/s","rate
      of the displacement: zr'' rear wheel rate"],["actuator/force","sensor_msgs/msg/JointState","effort","front","force","N","actuator
      force as applied (saturated), positive pushes the body up and the wheel down:
      u1"],["actuator/force","sensor_msgs/msg/JointState","effort","rear","force","N","actuator
      force as applied (saturated), positive pushes the body up and the wheel down:
      u2"]]}'
    halfcar.plant_parameters: '{"sprung_mass": 500.0, "pitch_inertia": 910.0, "a": 1.5,
      "b": 1.5, "suspension_stiffness": [10000.0, 10000.0], "suspension_damping": [1000.0,
      1000.0], "tyre_stiffness": [100000.0, 100000.0], "unsprung_mass": [30.0, 30.0],
      "deflection_limit": 0.1, "force_limit": 2500.0, "rate_hz": 1000, "mode": "lockstep",
      "command_timeout": 0.02}'
    halfcar.road: bump
    halfcar.road_parameters: '{"profile": "bump", "speed": 15.0, "wheelbase": 3.0, "bump_height":
      0.05, "bump_length": 3.0, "sine_amplitude": 0.006, "sine_frequency": 1.0, "iso_class":
      "D", "seed": 1}'
    halfcar.steady_state_from: 'null'
  duration:
    nanoseconds: 499000000
  files:
  - duration:
      nanoseconds: 499000000
    message_count: 3500
    path: ipid_bump_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 3500
  relative_file_paths:
  - ipid_bump_0.mcap
  ros_distro: jazzy
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 500
    topic_metadata:
      name: /halfcar/road/profile
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 500
    topic_metadata:
      name: /halfcar/body/accel
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/AccelStamped
      type_description_hash: RIHS01_ef1df9eabae0a708cc049a061ebcddc4e2a5f745730100ba680e086a9698b165
  - message_count: 500
    topic_metadata:
      name: /halfcar/body/corners
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 500
    topic_metadata:
      name: /halfcar/suspension/deflection
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 500
    topic_metadata:
      name: /halfcar/tyre/load
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 500
    topic_metadata:
      name: /halfcar/state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 500
    topic_metadata:
      name: /halfcar/actuator/force
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  version: 9
