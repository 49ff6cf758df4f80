# Copyright 2026 halfcar maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Road, plant and one controller, optionally recorded with ros2 bag record -s mcap.

    ros2 launch halfcar_bringup halfcar.launch.py controller:=pid road:=bump
    ros2 launch halfcar_bringup halfcar.launch.py controller:=mfaflc road:=random \\
        duration:=5 params_file:=my.yaml record:=true bag:=bags/mfaflc_random
    ros2 launch halfcar_bringup halfcar.launch.py controller:=pid composed:=true
    ros2 launch halfcar_bringup halfcar.launch.py controller:=mfaflc standby:=pid \
        namespace:=/car2

``standby:=`` starts more controller nodes (comma-separated) inactive, to be swapped
in by ``ros2 run halfcar_bringup halfcar_swap --to pid --namespace /car2`` (two
lifecycle transitions); a controller that leaves does not end the launch.

The nodes' parameters come from one generated file (the road preset, the
duration, then ``params_file``), written by the same code as run_graph.sh
uses (`halfcar_bringup.run.ros_params.run_parameters`), in the temporary
directory; the launch removes it when it shuts down (Ctrl-C, the plant's end), and
the next launch removes those of launches killed without a shutdown (SIGTERM,
SIGKILL).  The launch ends when the plant stops (its duration) or on Ctrl-C.
"""

import glob
import os
import re
import shutil
import subprocess
import tempfile
import time

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.actions import RegisterEventHandler, Shutdown
from launch.event_handlers import OnShutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from halfcar_bringup.run.ros_params import run_parameters, write_parameters_file


def _truthy(text: str) -> bool:
    return text.strip().lower() == 'true'   # the arguments' choices are 'true' and 'false'


REALTIME_PRIORITY = {'plant': 30, 'controller': 25, 'road': 20, 'recorder': 10}
"""SCHED_FIFO priorities of a realtime run, as run_graph.sh sets them (docs/ros2.md)."""


def _realtime_prefixes():
    """``chrt -f P`` (SCHED_FIFO) per process of a realtime run where permitted, else None."""
    try:
        ok = subprocess.run(['chrt', '-f', '20', 'true'], capture_output=True).returncode == 0
    except OSError:
        ok = False
    return {k: (f'chrt -f {p}' if ok else None) for k, p in REALTIME_PRIORITY.items()}


def _node_python():
    """The python3 first on PATH when it has numba and rclpy, else None (as run_graph.sh does).

    A node executable's #! names the interpreter colcon ran under; on these machines that is
    the shared Jazzy's venv, without numba (the kernels would run as plain Python).  numba is
    looked up, not imported (its import takes seconds on a busy machine); rclpy is imported.
    """
    exe = shutil.which('python3')
    if exe is None:
        return None
    probe = 'import importlib.util, sys, rclpy; sys.exit(importlib.util.find_spec("numba") is None)'
    ok = subprocess.run([exe, '-c', probe], capture_output=True).returncode == 0
    return exe if ok else None


def _prefixes(realtime: bool) -> dict:
    """The launch prefix of each process: SCHED_FIFO (realtime) and the nodes' interpreter."""
    fifo = _realtime_prefixes() if realtime else dict.fromkeys(REALTIME_PRIORITY)
    python = _node_python()
    out = {}
    for key, chrt in fifo.items():
        parts = [chrt, python if key != 'recorder' else None]
        out[key] = ' '.join(p for p in parts if p) or None
    return out


def _remove(path: str) -> None:
    """Remove the launch's generated parameter file (the nodes read it when they start)."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


_OURS = re.compile(r'halfcar_[a-z]+_[a-z]+_(\d+)_[^/]*\.params\.yaml')
"""The name of a parameter file this launch file writes: controller, road, the launch's PID."""


def remove_stale_parameter_files() -> list:
    """Remove the parameter files of earlier launches whose process is gone (a launch ended by
    SIGTERM or SIGKILL has no shutdown event); returns their paths.  Only this user's files of
    `_OURS`' name, only when their launch's PID is not running."""
    removed = []
    for path in glob.glob(os.path.join(tempfile.gettempdir(), 'halfcar_*.params.yaml')):
        found = _OURS.fullmatch(os.path.basename(path))
        try:
            if not found or os.stat(path).st_uid != os.getuid():
                continue
            os.kill(int(found.group(1)), 0)   # still running: its file stays
        except ProcessLookupError:
            _remove(path)
            removed.append(path)
        except OSError:   # gone meanwhile, or a process of another user: not ours to judge
            continue
    return removed


def _setup(context):
    controller = LaunchConfiguration('controller').perform(context)
    road = LaunchConfiguration('road').perform(context)
    duration = LaunchConfiguration('duration').perform(context).strip()
    params_file = LaunchConfiguration('params_file').perform(context).strip()
    record = _truthy(LaunchConfiguration('record').perform(context))
    composed = _truthy(LaunchConfiguration('composed').perform(context))
    namespace = LaunchConfiguration('namespace').perform(context)
    bag = LaunchConfiguration('bag').perform(context).strip()
    diagnostics = _truthy(LaunchConfiguration('diagnostics').perform(context))
    standby = [c.strip() for c in LaunchConfiguration('standby').perform(context).split(',')
               if c.strip()]

    params = run_parameters(controller, road, float(duration) if duration else None,
                            params_file or None, record, standby=standby)
    remove_stale_parameter_files()
    fd, path = tempfile.mkstemp(prefix=f'halfcar_{controller}_{road}_{os.getpid()}_',
                                suffix='.params.yaml')
    os.close(fd)
    write_parameters_file(path, params, namespace)
    actions = [LogInfo(msg=f'halfcar: {controller} on the {road} road, parameters in {path}'),
               RegisterEventHandler(OnShutdown(on_shutdown=lambda *_: _remove(path)))]
    prefix = _prefixes(params['plant_node']['mode'] == 'realtime')
    if composed:
        actions.append(Node(
            package='halfcar_bringup', executable='halfcar_composed', namespace=namespace,
            exec_name='halfcar_composed',
            arguments=['--controller', controller], parameters=[path], output='screen',
            prefix=prefix['plant'], on_exit=Shutdown(reason='halfcar_composed stopped')))
    else:
        actions += [
            Node(package='road_profile', executable='road_node', namespace=namespace,
                 exec_name='road_node', parameters=[path], output='screen',
                 prefix=prefix['road']),
            Node(package='halfcar_controller', executable=f'{controller}_node',
                 namespace=namespace, exec_name=f'{controller}_node', parameters=[path],
                 output='screen', prefix=prefix['controller']),
            *[Node(package='halfcar_controller', executable=f'{c}_node', namespace=namespace,
                   exec_name=f'{c}_node', arguments=['--inactive'], parameters=[path],
                   output='screen', prefix=prefix['controller']) for c in standby],
            Node(package='halfcar_plant', executable='plant_node', namespace=namespace,
                 exec_name='plant_node', parameters=[path], output='screen',
                 prefix=prefix['plant'], on_exit=Shutdown(reason='plant_node stopped')),
        ]
    if not bag:
        bag = f'halfcar_{controller}_{road}_{time.strftime("%Y%m%d-%H%M%S")}'
    if record:
        # halfcar_record outlives the nodes (the launch stops everything at once): complete bag.
        actions.append(Node(
            package='halfcar_bringup', executable='halfcar_record', exec_name='halfcar_record',
            arguments=['--out', bag, '--namespace', namespace,
                       *(['--diagnostics'] if diagnostics else [])], output='screen',
            prefix=prefix['recorder'], sigterm_timeout='40', sigkill_timeout='10'))
    return actions


def generate_launch_description():
    """Declare the arguments; the nodes are built once they are known."""
    return LaunchDescription([
        DeclareLaunchArgument('controller', default_value='pid',
                              choices=['passive', 'pid', 'ipid', 'mfaflc', 'skyhook',
                                       'groundhook', 'hybrid', 'lqr', 'lqg', 'hinf', 'mpc',
                                       'policy'],
                              description='controller node to run'),
        DeclareLaunchArgument('road', default_value='sine', choices=['bump', 'sine', 'random'],
                              description='road preset (SPEC section 4)'),
        DeclareLaunchArgument('duration', default_value='',
                              description='simulated time [s]; empty: the preset duration'),
        DeclareLaunchArgument('params_file', default_value='',
                              description='ROS 2 parameter file with overrides (optional)'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='record the seven topics with ros2 bag record -s mcap'),
        DeclareLaunchArgument('bag', default_value='',
                              description='bag directory (default: halfcar_C_R_TIME)'),
        DeclareLaunchArgument('composed', default_value='false', choices=['true', 'false'],
                              description='run road, plant and controller in one process'),
        DeclareLaunchArgument('namespace', default_value='/halfcar',
                              description='namespace of the nodes, their topics and clock'),
        DeclareLaunchArgument('diagnostics', default_value='false', choices=['true', 'false'],
                              description='with record:=true, record /diagnostics too'),
        DeclareLaunchArgument('standby', default_value='',
                              description='controllers started inactive beside `controller` '
                              '(comma-separated), swapped in by halfcar_swap'),
        OpaqueFunction(function=_setup),
    ])
