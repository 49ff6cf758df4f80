"""halfcar_record: ``ros2 bag record`` of the seven topics that outlives the graph it records.

``ros2 launch`` stops every process at once on Ctrl-C, SIGTERM or the plant's end,
so a recorder started directly would close its bag while the plant, the road and
the controller still flush their last messages.  This wrapper runs the recorder in
its own session (the launch's SIGINT does not reach it) and, on SIGINT or SIGTERM,
waits until no node publishes any recorded topic any more (every node of the graph
flushed and left; at most `--grace` s), then stops the recorder with SIGINT and
waits for it to finalise the bag.  The bag's custom data carries the field table
(`halfcar_plant.field_table`), as ``halfcar run``'s bags do.

    ros2 run halfcar_bringup halfcar_record --out BAG [--namespace /halfcar]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time

import rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from halfcar_plant.field_table import record_custom_data
from halfcar_plant.stop import StopFlag, stop_with_parent

from halfcar_bringup.run.ros_params import DEFAULT_NAMESPACE, RECORDED_TOPICS, write_recorder_qos


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='halfcar_record', description=__doc__.splitlines()[0])
    p.add_argument('--out', required=True, help='bag directory to write')
    p.add_argument('--namespace', default=DEFAULT_NAMESPACE)
    p.add_argument('--diagnostics', action='store_true',
                   help='record /diagnostics too (every node\'s live status)')
    p.add_argument('--grace', type=float, default=10.0,
                   help='longest wait [s] for the publishers to leave after a stop request')
    return p


def main(args=None) -> int:
    """Record until SIGINT/SIGTERM, then until the graph has left; exit with the recorder's code."""
    argv = list(sys.argv if args is None else args)
    opts = _parser().parse_args(remove_ros_args(args=argv)[1:])
    ns = '/' + opts.namespace.strip('/') if opts.namespace.strip('/') else ''
    topics = [f'{ns}/{t}' for t in RECORDED_TOPICS]
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    with StopFlag() as stop, tempfile.TemporaryDirectory(prefix='halfcar_record_') as tmp:
        stop_with_parent()
        node = rclpy.create_node('halfcar_record_watch')
        qos = write_recorder_qos(f'{tmp}/qos.yaml', opts.namespace)
        rec = subprocess.Popen(['ros2', 'bag', 'record', '-s', 'mcap', '-o', opts.out,
                                '--qos-profile-overrides-path', str(qos), '--custom-data',
                                record_custom_data(), '--topics', *topics,
                                *(['/diagnostics'] if opts.diagnostics else [])],
                               start_new_session=True)
        try:
            while not stop() and rec.poll() is None:
                time.sleep(0.1)
            deadline = time.monotonic() + opts.grace
            while (rec.poll() is None and time.monotonic() < deadline
                   and any(node.count_publishers(t) > 0 for t in topics)):
                time.sleep(0.1)
        finally:
            if rec.poll() is None:
                os.killpg(rec.pid, signal.SIGINT)
            try:
                code = rec.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(rec.pid, signal.SIGKILL)
                code = rec.wait()
            node.destroy_node()
            rclpy.try_shutdown()
    return 0 if code in (0, -signal.SIGINT) else code


if __name__ == '__main__':
    sys.exit(main())
