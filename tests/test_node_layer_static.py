"""The ROS 2 node layer, checked where rclpy is absent (issue 4).

rclpy cannot be installed here, so the node modules are never imported in
this file: they are parsed (ast) to check what they declare, while their
parameter tables and the run parameter builder live in the ROS-free cores
and are imported directly.  What needs a real Jazzy is in test_ros_nodes.py (skipped
without rclpy).  Covered here:

* importing the cores (every module of the four packages except the node
  modules) does not import rclpy or any ROS message package;
* the node modules declare their parameters from the spec tables the
  embedded graph uses, and the node-only tables are valid specs;
* the parameter file written for a run (`run.ros_params.run_parameters`) equals
  what `RunSpec.build` gives the embedded graph, and reads back through
  `run.param_files.load_params_file`;
* every console_script points at an existing module-level ``main``;
* every package.xml declares what its package imports;
* run_graph.sh passes ``bash -n`` and ``shellcheck``, lists the recorded
  topics, and (with a stand-in ``ros2`` command on PATH) starts and stops
  its processes in the right order on the duration's end, on Ctrl-C and when
  a node fails;
* the launch files and the composed module compile and declare what the docs
  say.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'src'
PACKAGES = ('road_profile', 'halfcar_plant', 'halfcar_controller', 'halfcar_bags',
            'halfcar_bringup', 'halfcar_gym')
SCRIPT = SRC / 'halfcar_bringup' / 'scripts' / 'run_graph.sh'
LAUNCH = SRC / 'halfcar_bringup' / 'launch'

NODE_MODULES = {
    'halfcar_plant.plant_node', 'halfcar_plant.ros_parameters', 'halfcar_plant.lean_loop',
    'halfcar_plant.ros_wire', 'halfcar_plant.node_main',
    'road_profile.road_node',
    'halfcar_controller.controller_node', 'halfcar_controller.passive_node',
    'halfcar_controller.pid_node', 'halfcar_controller.ipid_node',
    'halfcar_controller.mfaflc_node', 'halfcar_controller.skyhook_node',
    'halfcar_controller.groundhook_node', 'halfcar_controller.hybrid_node',
    'halfcar_controller.lqr_node', 'halfcar_controller.lqg_node',
    'halfcar_controller.hinf_node', 'halfcar_controller.mpc_node',
    'halfcar_controller.policy_node',
    'halfcar_bringup.composed', 'halfcar_bringup.record',
    'halfcar_plant.diagnostics', 'halfcar_bringup.swap',
}
"""Modules that import rclpy (the node layer); everything else is a ROS-free core."""

ROS_MODULES = ('rclpy', 'rcl_interfaces', 'sensor_msgs', 'geometry_msgs', 'rosgraph_msgs',
               'builtin_interfaces', 'launch', 'launch_ros', 'diagnostic_msgs', 'lifecycle_msgs')


def module_file(module: str) -> Path:
    pkg, _, rest = module.partition('.')
    path = SRC / pkg / pkg / rest.replace('.', '/')
    return path / '__init__.py' if path.is_dir() else path.with_suffix('.py')


def parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def core_modules() -> list[str]:
    out = []
    for pkg in PACKAGES:
        for path in sorted((SRC / pkg / pkg).rglob('*.py')):
            rel = path.relative_to(SRC / pkg).with_suffix('')
            name = '.'.join(rel.parts)
            if name.endswith('.__init__'):
                name = name[:-len('.__init__')]
            if name not in NODE_MODULES:
                out.append(name)
    return out


# ------------------------------------------------------------------------------ cores

def test_run_parameter_builder_needs_no_bag_library():
    """The launch file and --write-params import run_config: no rosbags or mcap behind it."""
    code = ('import sys, halfcar_bringup.run.ros_params; '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in ("rosbags", "mcap", '
            '"mcap_ros2", "matplotlib")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout.strip() == '[]'


def test_cores_do_not_import_rclpy():
    mods = core_modules()
    assert 'halfcar_plant.parameters' in mods and 'halfcar_bringup.run.graph' in mods
    assert {'halfcar_plant.lockstep', 'halfcar_plant.realtime', 'halfcar_plant.stamps',
            'halfcar_plant.qos'} <= set(mods), 'the protocols are ROS-free cores'
    code = textwrap.dedent(f'''
        import importlib, sys
        for name in {mods!r}:
            importlib.import_module(name)
        bad = sorted(m for m in sys.modules if m.split('.')[0] in {ROS_MODULES!r})
        print(repr(bad))
    ''')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '[]', f'cores imported ROS modules: {out.stdout}'


def test_core_sources_have_no_ros_import():
    for name in core_modules():
        path = SRC / name / name / '__init__.py' if '.' not in name else module_file(name)
        tree = parse(path)
        for node in ast.walk(tree):
            roots = []
            if isinstance(node, ast.Import):
                roots = [a.name.split('.')[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                roots = [node.module.split('.')[0]]
            assert not set(roots) & set(ROS_MODULES), f'{name} imports {roots}'


# ------------------------------------------------------------------------------ tables

def _imports(tree: ast.Module) -> dict[str, str]:
    """Imported name -> 'module' (relative modules keep their leading dots)."""
    out = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            mod = '.' * node.level + (node.module or '')
            for alias in node.names:
                out[alias.asname or alias.name] = mod
    return out


def _calls(tree: ast.Module, func: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and ((isinstance(n.func, ast.Name) and n.func.id == func)
                 or (isinstance(n.func, ast.Attribute) and n.func.attr == func))]


def _arg_names(call: ast.Call) -> list[str]:
    out = []
    for a in call.args:
        if isinstance(a, ast.Name):
            out.append(a.id)
        elif isinstance(a, ast.Call) and isinstance(a.func, ast.Name):
            out.append(a.func.id + '()')
    return out


def test_plant_node_declares_the_embedded_graph_table():
    tree = parse(module_file('halfcar_plant.plant_node'))
    imp = _imports(tree)
    assert imp['PLANT_PARAMETERS'] == 'halfcar_plant.parameters'
    assert imp['PLANT_NODE_PARAMETERS'] == 'halfcar_plant.parameters'
    assert imp['SpecParameters'] == 'halfcar_plant.ros_parameters'
    assert imp['Plant'] == 'halfcar_plant.plant' and imp['CommandGate'] == 'halfcar_plant.plant'
    (call,) = _calls(tree, 'SpecParameters')
    assert _arg_names(call) == ['self', 'PLANT_PARAMETERS', 'PLANT_NODE_PARAMETERS']
    assert _calls(tree, 'from_parameters'), 'VehicleParams.from_parameters builds the plant'


def test_road_node_declares_the_embedded_graph_table():
    tree = parse(module_file('road_profile.road_node'))
    imp = _imports(tree)
    assert imp['ROAD_PARAMETERS'] == 'road_profile.parameters'
    assert imp['make_road'] == 'road_profile.factory'
    assert imp['ROAD_NODE_PARAMETERS'] == 'road_profile.parameters'
    (call,) = _calls(tree, 'SpecParameters')
    assert _arg_names(call) == ['self', 'ROAD_PARAMETERS', 'ROAD_NODE_PARAMETERS']
    assert _calls(tree, 'make_road')


def test_controller_node_declares_the_registry_table():
    tree = parse(module_file('halfcar_controller.controller_node'))
    (call,) = _calls(tree, 'SpecParameters')
    assert call.args[1].attr == 'parameters'  # self.entry.parameters: the registry table
    assert _arg_names(call) == ['self', 'CONTROLLER_NODE_PARAMETERS']
    assert _calls(tree, 'get') and _calls(tree, 'create'), 'registry.get(name).create(values)'
    for name in ('passive', 'pid', 'ipid', 'mfaflc', 'skyhook', 'groundhook', 'hybrid', 'lqr',
                 'lqg', 'hinf', 'mpc'):
        mod = parse(module_file(f'halfcar_controller.{name}_node'))
        consts = {n.targets[0].id: n.value.value for n in mod.body
                  if isinstance(n, ast.Assign) and isinstance(n.value, ast.Constant)}
        assert consts['CONTROLLER'] == name


@pytest.fixture(scope='module')
def node_tables():
    """The node-only tables, from the ROS-free cores the node modules import them from."""
    from halfcar_controller.base import CONTROLLER_NODE_PARAMETERS
    from halfcar_plant.parameters import PLANT_NODE_PARAMETERS
    from road_profile.parameters import ROAD_NODE_PARAMETERS

    return {'PLANT_NODE_PARAMETERS': PLANT_NODE_PARAMETERS,
            'ROAD_NODE_PARAMETERS': ROAD_NODE_PARAMETERS,
            'CONTROLLER_NODE_PARAMETERS': CONTROLLER_NODE_PARAMETERS}


def test_node_only_tables_are_valid_and_disjoint(node_tables):
    from halfcar_controller import registry
    from halfcar_plant.parameters import PLANT_PARAMETERS
    from road_profile.parameters import ROAD_PARAMETERS

    pairs = [(PLANT_PARAMETERS, node_tables['PLANT_NODE_PARAMETERS']),
             (ROAD_PARAMETERS, node_tables['ROAD_NODE_PARAMETERS'])]
    pairs += [(e.parameters, node_tables['CONTROLLER_NODE_PARAMETERS'])
              for e in registry.CONTROLLERS.values()]
    for core, extra in pairs:
        names = [s.name for s in core] + [s.name for s in extra]
        assert len(names) == len(set(names)), f'duplicate parameter in {names}'
        for spec in (*core, *extra):
            spec.validate(spec.default)
            assert spec.description
    assert {s.name for s in node_tables['ROAD_NODE_PARAMETERS']} == {'mode', 'rate_hz',
                                                                     'duration'}
    plant = {s.name: s for s in PLANT_PARAMETERS + node_tables['PLANT_NODE_PARAMETERS']}
    for spec in node_tables['ROAD_NODE_PARAMETERS']:
        assert spec is plant[spec.name], 'road_node shares the plant spec object'


@pytest.fixture(scope='module')
def composed():
    """`run_parameters`, `write_parameters_file`, RECORDED_TOPICS (ROS-free, run_config.py)."""
    from halfcar_bringup.run import ros_params as run_config

    return vars(run_config)


@pytest.mark.parametrize('controller', ['passive', 'pid', 'ipid', 'mfaflc'])
@pytest.mark.parametrize('road', ['bump', 'sine', 'random'])
def test_run_parameters_match_the_embedded_graph(composed, controller, road):
    from halfcar_bringup.run.presets import PRESETS
    from halfcar_bringup.run.spec import RunSpec
    from halfcar_controller import registry

    params = composed['run_parameters'](controller, road)
    entry = registry.get(controller)
    assert set(params) == {'plant_node', 'road_node', entry.node_name}
    spec = RunSpec.from_sources(controller, road)
    road_obj, plant, ctrl = spec.build()
    duration, plant_values = spec.duration, spec.plant
    p = params['plant_node']
    assert {k: p[k] for k in plant_values} == {
        k: (list(v) if isinstance(v, tuple) else v) for k, v in plant_values.items()}
    assert p['duration'] == duration == PRESETS[road].duration
    assert p['wait_for_recorder'] is False
    r = params['road_node']
    expected_road = spec.road_values
    assert {k: r[k] for k in expected_road} == expected_road
    assert r['wheelbase'] == plant_values['a'] + plant_values['b']
    assert (r['mode'], r['rate_hz'], r['use_sim_time']) == ('lockstep', 1000, True)
    c = params[entry.node_name]
    assert c['sample_time'] == 1.0 / plant_values['rate_hz'] == plant.dt
    assert c['force_limit'] == plant_values['force_limit'] == ctrl.force_limit
    assert c['use_sim_time'] is True
    names = {s.name for s in entry.parameters} | {'sample_time', 'use_sim_time'}
    assert set(c) <= names


def test_run_parameters_take_a_params_file(composed, tmp_path):
    from halfcar_bringup.run import param_files as config
    from halfcar_plant.parameters import ParameterError

    user = tmp_path / 'user.yaml'
    user.write_text(textwrap.dedent('''
        /**:
          ros__parameters:
            use_sim_time: true
        /halfcar/plant_node:
          ros__parameters:
            sprung_mass: 550
            unsprung_mass: [27, 33]
            a: 1.4
            lockstep_wait: 0.2
        pid_node:
          ros__parameters:
            kp: 20
        road_node:
          ros__parameters:
            speed: 10.0
    '''))
    params = composed['run_parameters']('pid', 'bump', 1.5, str(user), True)
    p, r, c = params['plant_node'], params['road_node'], params['pid_node']
    assert p['sprung_mass'] == 550.0 and p['unsprung_mass'] == [27.0, 33.0]
    assert p['lockstep_wait'] == 0.2 and p['duration'] == 1.5 and p['wait_for_recorder'] is True
    assert r['speed'] == 10.0 and r['profile'] == 'bump' and r['wheelbase'] == 1.4 + 1.5
    assert c['kp'] == 20.0
    out = composed['write_parameters_file'](tmp_path / 'run.yaml', params, '/halfcar')
    text = out.read_text()
    assert '/halfcar/plant_node:' in text and '/halfcar/pid_node:' in text
    back = config.load_params_file(out)
    assert back['plant_node']['sprung_mass'] == 550.0
    assert back['road_node'] == r and back['pid_node'] == c

    bad = tmp_path / 'bad.yaml'
    bad.write_text('plant_node:\n  ros__parameters:\n    sprung_mass: -1.0\n')
    with pytest.raises(ParameterError, match=r'plant_node\.sprung_mass = -1\.0 is not allowed: '
                       r'expected a finite number in \[100, 3000\]'):
        composed['run_parameters']('pid', 'bump', None, str(bad))
    unknown = tmp_path / 'unknown.yaml'
    unknown.write_text('plant_node:\n  ros__parameters:\n    sprung_mas: 500.0\n')
    with pytest.raises(ParameterError, match='sprung_mas'):
        composed['run_parameters']('pid', 'bump', None, str(unknown))
    other = tmp_path / 'other.yaml'
    other.write_text('mpc9_node:\n  ros__parameters:\n    kp: 1.0\n')
    with pytest.raises(ParameterError, match='mpc9_node is not a node of this graph'):
        composed['run_parameters']('pid', 'bump', None, str(other))
    shared = tmp_path / 'shared.yaml'  # one file tuning every controller serves any of them
    shared.write_text('ipid_node:\n  ros__parameters:\n    force_limit: 2000.0\n')
    assert 'ipid_node' not in composed['run_parameters']('pid', 'bump', None, str(shared))
    shared.write_text('ipid_node:\n  ros__parameters:\n    force_limit: -1.0\n')
    with pytest.raises(ParameterError, match=r'ipid_node\.force_limit = -1\.0'):
        composed['run_parameters']('pid', 'bump', None, str(shared))


def test_recorded_topics_are_the_bag_topics(composed):
    from halfcar_bags.messages import TOPICS

    assert tuple(composed['RECORDED_TOPICS']) == tuple(TOPICS)
    m = re.search(r'^TOPICS=\(([^)]*)\)', SCRIPT.read_text(), re.M)
    assert m and tuple(m.group(1).split()) == tuple(TOPICS)


# ------------------------------------------------------------------------------ packaging

def _console_scripts(setup_py: Path) -> list[str]:
    tree = parse(setup_py)
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == 'console_scripts':
                    return [e.value for e in v.elts]
    return []


EXPECTED_SCRIPTS = {
    'road_profile': {'road_node'}, 'halfcar_plant': {'plant_node'},
    'halfcar_controller': {'passive_node', 'pid_node', 'ipid_node', 'mfaflc_node',
                           'skyhook_node', 'groundhook_node', 'hybrid_node', 'lqr_node',
                           'lqg_node', 'hinf_node', 'mpc_node', 'policy_node'},
    'halfcar_bags': set(),
    'halfcar_bringup': {'halfcar', 'halfcar_composed', 'halfcar_record', 'halfcar_swap'},
    'halfcar_gym': set(),
}


@pytest.mark.parametrize('pkg', PACKAGES)
def test_console_scripts_exist(pkg):
    scripts = _console_scripts(SRC / pkg / 'setup.py')
    names = set()
    for entry in scripts:
        name, _, target = (s.strip() for s in entry.partition('='))
        module, _, func = target.partition(':')
        names.add(name)
        path = module_file(module)
        assert path.is_file(), f'{entry}: no {path}'
        tree = parse(path)
        funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert func in funcs, f'{entry}: {module} has no module-level {func}()'
    assert names == EXPECTED_SCRIPTS[pkg]
    cfg = (SRC / pkg / 'setup.cfg').read_text()
    assert f'script_dir=$base/lib/{pkg}' in cfg and f'install_scripts=$base/lib/{pkg}' in cfg


IMPORT_KEYS = {'numpy': 'python3-numpy', 'yaml': 'python3-yaml',
               'matplotlib': 'python3-matplotlib', 'lz4': 'python3-lz4', 'numba': 'python3-numba',
               'scipy': 'python3-scipy'}
EXTRA_STDLIB = {'compression'}  # Python 3.14's zstd, imported behind a version check


def _package_imports(pkg: str) -> set[str]:
    files = list((SRC / pkg / pkg).rglob('*.py'))
    if pkg == 'halfcar_bringup':
        files += list(LAUNCH.glob('*.py'))
    roots = set()
    for path in files:
        for node in ast.walk(parse(path)):
            if isinstance(node, ast.Import):
                roots |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                roots.add(node.module.split('.')[0])
    return {r for r in roots if r not in sys.stdlib_module_names and r not in EXTRA_STDLIB
            and r not in ('__future__', pkg)}


@pytest.mark.parametrize('pkg', PACKAGES)
def test_package_xml_declares_every_import(pkg):
    text = (SRC / pkg / 'package.xml').read_text()
    root = ET.fromstring(text)
    assert root.get('format') == '3' and root.findtext('name') == pkg
    assert root.find('export/build_type').text == 'ament_python'
    deps = {e.text for e in root.findall('exec_depend')}
    pip = set()
    for m in re.finditer(r'<!--\s*pip[^:]*:([^-]*)-->', text):
        pip |= set(m.group(1).split())
    missing = {r for r in _package_imports(pkg)
               if IMPORT_KEYS.get(r, r) not in deps and r not in pip}
    assert not missing, f'{pkg}/package.xml lacks exec_depend for {sorted(missing)}'


def test_bringup_installs_launch_config_scripts():
    text = (SRC / 'halfcar_bringup' / 'setup.py').read_text()
    for pattern in ("'launch/*.launch.py'", "'config/*.yaml'", "'scripts/*.sh'"):
        assert pattern in text
    # ros2 run looks for executables in lib/<pkg>
    assert "(os.path.join('lib', package_name), glob('scripts/*.sh'))" in text
    assert sorted(p.name for p in LAUNCH.glob('*.launch.py')) == [
        'halfcar.launch.py', 'halfcar_composed.launch.py']


# ------------------------------------------------------------------------------ launch, composed

def test_launch_files_and_composed_compile():
    for path in [*LAUNCH.glob('*.launch.py'), module_file('halfcar_bringup.composed')]:
        compile(path.read_text(), str(path), 'exec')
    tree = parse(LAUNCH / 'halfcar.launch.py')
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)
    declared = {c.args[0].value for c in _calls(tree, 'DeclareLaunchArgument')}
    assert declared == {'controller', 'road', 'duration', 'params_file', 'record', 'bag',
                        'composed', 'namespace', 'standby', 'diagnostics'}
    recorder = [c for c in _calls(tree, 'Node')
                if any(k.arg == 'executable' and getattr(k.value, 'value', None) == 'halfcar_record'
                       for k in c.keywords)]
    assert recorder, 'the launch file records through halfcar_record'
    choices = {c.args[0].value: c for c in _calls(tree, 'DeclareLaunchArgument')}
    # _setup reads them as exactly 'true' / 'false'
    for flag in ('record', 'composed', 'diagnostics'):
        kw = {k.arg: k.value for k in choices[flag].keywords}
        assert [e.value for e in kw['choices'].elts] == ['true', 'false']
    composed_launch = parse(LAUNCH / 'halfcar_composed.launch.py')
    assert _calls(composed_launch, 'FindPackageShare')
    assert _calls(composed_launch, 'PathJoinSubstitution')


def test_node_modules_follow_the_jazzy_main_shape():
    """The shape is written once (`node_main.run_node`); every node's main() goes through it."""
    shape = module_file('halfcar_plant.node_main').read_text()
    for text in ('rclpy.init(', 'SignalHandlerOptions.NO', 'StopFlag()', 'stop_with_parent()',
                 'except (KeyboardInterrupt, ExternalShutdownException)', 'finally:',
                 'destroy_node()', 'rclpy.try_shutdown()'):
        assert text in shape, f'node_main: no {text}'
    for module in ('halfcar_plant.plant_node', 'road_profile.road_node',
                   'halfcar_controller.controller_node', 'halfcar_bringup.composed',
                   'halfcar_plant.node_main'):
        src = module_file(module).read_text()
        assert 'with rclpy.init' not in src, f'{module}: Rolling-only idiom'
        assert 'time.sleep' not in src, f'{module}: no sleeping in a node'
        if module != 'halfcar_plant.node_main':
            tree = parse(module_file(module))
            assert _imports(tree).get('run_node') == 'halfcar_plant.node_main', module
            assert _calls(tree, 'run_node'), f'{module}: its main() is not run_node'
            assert 'rclpy.init(' not in src, f'{module}: a second copy of the main() shape'


# ------------------------------------------------------------------------------ run_graph.sh

def test_run_graph_script_bash_n():
    assert os.access(SCRIPT, os.X_OK), 'run_graph.sh must be executable'
    out = subprocess.run(['bash', '-n', str(SCRIPT)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_run_graph_script_shellcheck():
    exe = shutil.which('shellcheck')
    if exe is None:
        msg = 'shellcheck is not installed (apt-get install -y shellcheck)'
        if os.environ.get('CI') == 'true':
            pytest.fail(msg)
        pytest.skip(msg)
    out = subprocess.run([exe, str(SCRIPT)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


STAND_IN = r'''#!/usr/bin/env bash
# stand-in for the ros2 command: records how each process was started and stopped
log=$STUB_LOG
if [ "$2" = --prefix ]; then set -- "$1" "${@:4}"; fi   # ros2 run --prefix PYTHON pkg exe
what="$2 $3"
case "$*" in
  *--write-params*)
    prev=''; for a in "$@"; do [ "$prev" = --write-params ] && f=$a; prev=$a; done
    echo 'x: 1' > "$f"; exit 0 ;;
  *'halfcar metrics'*) exit 0 ;;
esac
echo "start $what" >> "$log"
trap 'echo "INT $what" >> "$log"; exit 0' INT
if [ "$3" = "$STUB_END" ]; then
  sleep "$STUB_SECONDS"; echo "end $what" >> "$log"; exit "$STUB_RC"
fi
if [ "$3" = "${STUB_LATER:-}" ]; then   # a second process that ends, later
  sleep "$STUB_LATER_SECONDS"; echo "end $what" >> "$log"; exit 0
fi
while :; do sleep 0.05; done
'''


def _stand_in(tmp_path, end, seconds, rc):
    """The stand-in ``ros2`` on PATH: (argv of the script, its environment, the event log)."""
    bindir = tmp_path / 'bin'
    bindir.mkdir(exist_ok=True)
    stub = bindir / 'ros2'
    stub.write_text(STAND_IN)
    stub.chmod(0o755)
    log = tmp_path / 'log'
    log.write_text('')
    # the workspace's packages importable, as a sourced install/setup.bash makes them: the
    # script reads the field table (halfcar_plant.field_table, standard library only)
    path = os.pathsep.join(p for p in (str(SRC / 'halfcar_plant'), os.environ.get('PYTHONPATH'))
                           if p)
    env = dict(os.environ, PATH=f'{bindir}:{os.environ["PATH"]}', STUB_LOG=str(log),
               STUB_END=end, STUB_SECONDS=seconds, STUB_RC=rc, PYTHONPATH=path)
    argv = [str(SCRIPT), '--controller', 'pid', '--road', 'bump', '--out', str(tmp_path / 'out')]
    return argv, env, log


def _run_script(tmp_path, end='plant_node', seconds='0.5', rc='0', interrupt_after=None,
                later=None):
    argv, env, log = _stand_in(tmp_path, end, seconds, rc)
    if later is not None:
        env.update(STUB_LATER=later[0], STUB_LATER_SECONDS=later[1])
    # SIGINT to the script's own process group (kill -INT from another shell; a terminal's
    # Ctrl-C is the pty test below).
    proc = subprocess.Popen(argv, env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    if interrupt_after is not None:
        time.sleep(interrupt_after)
        os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    events = log.read_text().split('\n')
    return proc.returncode, out, err, [e for e in events if e]


def _stops(events):
    return [e.split(' ', 1)[1] for e in events if e.startswith(('INT', 'end'))]


ORDER = ['halfcar_plant plant_node', 'halfcar_controller pid_node', 'road_profile road_node',
         'record -s']


@pytest.mark.skipif(sys.platform != 'linux', reason='process groups as on Linux')
def test_run_graph_script_stops_in_order_at_the_end(tmp_path):
    rc, out, err, events = _run_script(tmp_path)
    assert rc == 0, err
    assert sorted(e for e in events if e.startswith('start')) == sorted(
        f'start {w}' for w in ORDER)
    assert _stops(events) == ORDER, events
    assert 'bag: ' in out
    # the recorder's QoS: the graph's profile on every recorded topic
    import yaml

    from halfcar_bringup.run.ros_params import RECORDED_TOPICS
    from halfcar_plant.qos import recorder_overrides
    (qos,) = (tmp_path / 'out').glob('*.recorder_qos.yaml')
    assert yaml.safe_load(qos.read_text()) == recorder_overrides(
        [f'/halfcar/{t}' for t in RECORDED_TOPICS])


@pytest.mark.skipif(sys.platform != 'linux', reason='process groups as on Linux')
def test_run_graph_script_ctrl_c_stops_plant_first(tmp_path):
    rc, out, err, events = _run_script(tmp_path, seconds='30', interrupt_after=1.5)
    assert rc == 0, err
    assert _stops(events) == ORDER, events
    assert 'interrupted' in err


def _run_script_on_a_terminal(tmp_path, ctrl_c_at):
    """Run the script with a pseudo-terminal and type Ctrl-C at the given times [s]."""
    import pty

    argv, env, log = _stand_in(tmp_path, 'plant_node', '30', '0')
    pid, fd = pty.fork()
    if pid == 0:  # the child: the script, with the pty as its controlling terminal
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.execve(argv[0], argv, env)
    start = time.monotonic()
    for at in ctrl_c_at:
        time.sleep(max(0.0, start + at - time.monotonic()))
        os.write(fd, b'\x03')  # the terminal driver sends SIGINT to its foreground group
    output = b''
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            break
        if not chunk:
            break
        output += chunk
    _, status = os.waitpid(pid, 0)
    os.close(fd)
    events = [e for e in log.read_text().split('\n') if e]
    return os.waitstatus_to_exitcode(status), output.decode(errors='replace'), events


@pytest.mark.skipif(sys.platform != 'linux', reason='process groups and ptys as on Linux')
def test_run_graph_script_ctrl_c_on_a_terminal_stops_in_order(tmp_path):
    rc, output, events = _run_script_on_a_terminal(tmp_path, [1.5])
    assert _stops(events) == ORDER, events
    assert 'interrupted' in output and 'bag: ' in output
    assert rc == 0, output


@pytest.mark.skipif(sys.platform != 'linux', reason='process groups and ptys as on Linux')
def test_run_graph_script_second_ctrl_c_still_stops_everything(tmp_path):
    rc, output, events = _run_script_on_a_terminal(tmp_path, [1.5, 1.65, 1.8])
    assert _stops(events) == ORDER, events  # the recorder too: the bag gets closed


@pytest.mark.skipif(sys.platform != 'linux', reason='process groups as on Linux')
def test_run_graph_script_reports_a_failed_node(tmp_path):
    rc, out, err, events = _run_script(tmp_path, end='road_node', seconds='0.3', rc='2')
    assert rc == 1
    assert 'road_node exited early' in err
    assert _stops(events)[0] == 'road_profile road_node'
    assert _stops(events)[1:] == ['halfcar_plant plant_node', 'halfcar_controller pid_node',
                                  'record -s']


def test_run_graph_script_runs_on_when_a_controller_leaves(tmp_path):
    """A controller may leave (a swap by hand): the graph ends when the plant does."""
    rc, out, err, events = _run_script(tmp_path, end='pid_node', seconds='0.3', rc='2',
                                       later=('plant_node', '1.5'))
    assert rc == 0, err
    assert 'pid_node left; the graph runs on' in err and 'exited early' not in err
    assert events.index('end halfcar_controller pid_node') < events.index(
        'end halfcar_plant plant_node')
    assert _stops(events)[0] == 'halfcar_controller pid_node'
    assert _stops(events)[1:] == ['halfcar_plant plant_node', 'road_profile road_node',
                                  'record -s']


def test_numpy_is_the_array_type_of_the_cores():
    # The node layer converts message arrays with np.array(..., dtype=float): the
    # cores must accept float64 arrays of shape (2,) (what the embedded graph passes).
    from halfcar_plant.model import VehicleParams
    from halfcar_plant.plant import Plant

    plant = Plant(VehicleParams(), dt=1e-3)
    out = plant.outputs(np.array([0.0, 0.0]))
    assert out.corner_pos.dtype == np.float64 and out.corner_pos.shape == (2,)
    assert isinstance(out.corner_pos.tolist()[0], float)


def test_stamp_grid_round_trips():
    from halfcar_plant.plant import ns_step, step_ns

    for rate in (100, 1000, 3000, 20000):
        for k in (0, 1, 2, 999, 1000, 123456, 10**7):
            ns = step_ns(k, rate)
            assert ns_step(ns, rate) == k
            assert abs(ns - k * 1e9 / rate) <= 0.5 + 1e-6 * k
    assert step_ns(1500, 1000) == 1_500_000_000


def test_metrics_without_the_bag_libraries_is_one_line(tmp_path):
    """run_graph.sh ends with ``halfcar metrics``: without rosbags it says so, no traceback."""
    (tmp_path / 'bag').mkdir()
    code = ('import sys; sys.modules["rosbags"] = None; '
            'from halfcar_bringup.cli.main import main; '
            f'sys.exit(main(["metrics", {str(tmp_path / "bag")!r}]))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        'halfcar: error: reading bags needs the bag libraries (rosbags is missing): '
        'pip install rosbags mcap mcap-ros2-support zstandard']


def test_composed_builds_its_own_parameters_from_its_options():
    """``halfcar_composed --road R --duration S`` runs that case (it ignored them before)."""
    tree = parse(module_file('halfcar_bringup.composed'))
    names = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    assert {'road', 'duration', 'params', 'record', 'namespace', '--params-file'} <= names
