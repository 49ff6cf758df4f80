"""What the bag writer needs of rosbags, frozen: the topics' definitions and payloads.

Building rosbags' Jazzy typestore costs 0.1-0.3 s per process, most of a recorded run's bag
set-up, and the writer needs only two message definitions (with their RIHS01 hashes) and one
sentinel payload per topic (`halfcar_plant.wire.sentinel_payload`, the bytes
`halfcar_bags.messages.TopicLayout` reads its layout from). Both tables are rosbags' own
output, written by ``python -m halfcar_bags.refreeze`` (do not edit by hand);
tests/test_bag_wire.py checks them against rosbags, byte for byte. Types and topics not in
them go through rosbags as before.
"""

from __future__ import annotations

DEFINITIONS: dict[str, tuple[str, str]] = {
    'geometry_msgs/msg/AccelStamped': (
        'std_msgs/Header header\n'
        'geometry_msgs/Accel accel\n'
        '========================================================================'
        '========\n'
        'MSG: std_msgs/Header\n'
        'builtin_interfaces/Time stamp\n'
        'string frame_id\n'
        '========================================================================'
        '========\n'
        'MSG: builtin_interfaces/Time\n'
        'int32 sec\n'
        'uint32 nanosec\n'
        '========================================================================'
        '========\n'
        'MSG: geometry_msgs/Accel\n'
        'geometry_msgs/Vector3 linear\n'
        'geometry_msgs/Vector3 angular\n'
        '========================================================================'
        '========\n'
        'MSG: geometry_msgs/Vector3\n'
        'float64 x\n'
        'float64 y\n'
        'float64 z\n'
        , 'RIHS01_ef1df9eabae0a708cc049a061ebcddc4e2a5f745730100ba680e086a9698b165'),
    'sensor_msgs/msg/JointState': (
        'std_msgs/Header header\n'
        'string[] name\n'
        'float64[] position\n'
        'float64[] velocity\n'
        'float64[] effort\n'
        '========================================================================'
        '========\n'
        'MSG: std_msgs/Header\n'
        'builtin_interfaces/Time stamp\n'
        'string frame_id\n'
        '========================================================================'
        '========\n'
        'MSG: builtin_interfaces/Time\n'
        'int32 sec\n'
        'uint32 nanosec\n'
        , 'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e'),
}
"""msgtype -> (full ros2msg definition, RIHS01 type hash)"""

SENTINEL_PAYLOADS: dict[str, bytes] = {
    'road/profile': bytes.fromhex(
        '000100005aa5a55a5a5a5a3a0100000000000000020000000600000066726f6e7400000005000000'
        '7265617200000000020000005a010000a5a5f57f5a020000a5a5f57f02000000000000005a030000'
        'a5a5f57f5a040000a5a5f57f00000000'
    ),
    'body/accel': bytes.fromhex(
        '000100005aa5a55a5a5a5a3a05000000626f64790000000000000000000000000000000000000000'
        '000000005a010000a5a5f57f00000000000000005a020000a5a5f57f0000000000000000'
    ),
    'body/corners': bytes.fromhex(
        '000100005aa5a55a5a5a5a3a0100000000000000020000000600000066726f6e7400000005000000'
        '7265617200000000020000005a010000a5a5f57f5a020000a5a5f57f02000000000000005a030000'
        'a5a5f57f5a040000a5a5f57f02000000000000005a050000a5a5f57f5a060000a5a5f57f'
    ),
    'suspension/deflection': bytes.fromhex(
        '000100005aa5a55a5a5a5a3a0100000000000000020000000600000066726f6e7400000005000000'
        '7265617200000000020000005a010000a5a5f57f5a020000a5a5f57f02000000000000005a030000'
        'a5a5f57f5a040000a5a5f57f00000000'
    ),
    'tyre/load': bytes.fromhex(
        '000100005aa5a55a5a5a5a3a0100000000000000020000000600000066726f6e7400000005000000'
        '7265617200000000020000005a010000a5a5f57f5a020000a5a5f57f00000000020000005a030000'
        'a5a5f57f5a040000a5a5f57f'
    ),
    'state': bytes.fromhex(
        '000100005aa5a55a5a5a5a3a01000000000000000400000006000000686561766500000006000000'
        '70697463680000000c000000776865656c5f66726f6e74000b000000776865656c5f726561720000'
        '040000005a010000a5a5f57f5a020000a5a5f57f5a030000a5a5f57f5a040000a5a5f57f04000000'
        '000000005a050000a5a5f57f5a060000a5a5f57f5a070000a5a5f57f5a080000a5a5f57f00000000'
    ),
    'actuator/force': bytes.fromhex(
        '000100005aa5a55a5a5a5a3a0100000000000000020000000600000066726f6e7400000005000000'
        '72656172000000000000000000000000020000005a010000a5a5f57f5a020000a5a5f57f'
    ),
}
"""topic -> CDR payload of `halfcar_plant.wire.SENTINEL_STAMP` and the sentinels"""
