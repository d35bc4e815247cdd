"""The ROS package as colcon, rosdep and ros2 launch see it: the manifest, a colcon build, the launch file,
and the console scripts on an install without ROS 2."""
from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from excavator_dynamics.config import config_dir

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'excavator_dynamics'
# rosdep keys of rosdistro's rosdep/python.yaml (checked against its master in December 2026) and the ROS
# packages of every distribution since Humble: what rosdep can resolve for this manifest.
ROSDEP_KEYS = {'python3-numpy', 'python3-scipy', 'python3-yaml', 'python3-numba', 'python3-rosbags-pip',
               'mcap-ros2-support', 'python3-pytest'}
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'sensor_msgs', 'geometry_msgs',
                'nav_msgs', 'std_srvs', 'rosgraph_msgs', 'tf2_msgs', 'trajectory_msgs', 'diagnostic_msgs', 'launch',
                'launch_ros', 'rviz2'}   # rviz2: the launch file's rviz:=true


def test_catkin_pkg_reads_the_manifest_without_warnings():
    catkin_pkg = pytest.importorskip('catkin_pkg.package')
    warnings: list[str] = []
    pkg = catkin_pkg.parse_package(str(ROOT / 'package.xml'), warnings=warnings)
    pkg.validate(warnings=warnings)
    assert warnings == []
    assert pkg.name == PACKAGE and pkg.get_build_type() == 'ament_python'
    (maintainer,) = pkg.maintainers
    assert maintainer.email == 'excavator-dynamics@users.noreply.github.com'
    keys = {d.name for d in pkg.exec_depends + pkg.test_depends}
    assert keys - ROS_PACKAGES <= ROSDEP_KEYS, keys - ROS_PACKAGES - ROSDEP_KEYS


def test_colcon_builds_an_ament_python_package_with_its_share_files(tmp_path):
    colcon = shutil.which('colcon', path=str(Path(sys.executable).parent)) or shutil.which('colcon')
    if colcon is None:
        pytest.skip('colcon is not installed (pip install excavator_dynamics[colcon])')
    env = {**os.environ, 'AMENT_PREFIX_PATH': sys.prefix}
    listed = subprocess.run([colcon, 'list', '--base-paths', str(ROOT)], capture_output=True, text=True,
                            env=env, check=True).stdout
    assert f'{PACKAGE}\t{ROOT}\t(ros.ament_python)' in listed
    subprocess.run([colcon, '--log-base', str(tmp_path / 'log'), 'build', '--base-paths', str(ROOT),
                    '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install'),
                    '--event-handlers', 'console_direct-'], cwd=tmp_path, env=env, check=True,
                   capture_output=True)
    prefix = tmp_path / 'install' / PACKAGE
    assert (prefix / 'share/ament_index/resource_index/packages' / PACKAGE).is_file()
    # what `source install/setup.bash` + get_package_share_directory / ros2 launch / ros2 run then find
    code = ('from ament_index_python.packages import get_package_share_directory as d; '
            f'print(d("{PACKAGE}"))')
    share = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True,
                           env={**os.environ, 'AMENT_PREFIX_PATH': str(prefix)}).stdout.strip()
    assert Path(share) == prefix / 'share' / PACKAGE
    for rel in ('package.xml', 'launch/excavator_sim.launch.py', 'rviz/excavator.rviz',
                'foxglove/excavator_layout.json', 'config/excavator_sim.yaml'):
        assert (Path(share) / rel).is_file(), rel
    for exe in ('excavator_sim', 'excavator', 'excavator_commander', 'excavator_controller'):
        assert (prefix / 'lib' / PACKAGE / exe).is_file(), exe


def test_launch_file_declares_every_node_parameter():
    """launch / launch_ros have no wheels: the file is compiled and read, never imported."""
    from excavator_dynamics.ros.parameters import PARAMETERS
    source = (ROOT / 'launch/excavator_sim.launch.py').read_text()
    tree = ast.parse(compile(source, 'excavator_sim.launch.py', 'exec', ast.PyCF_ONLY_AST))
    names = next(node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                 and any(isinstance(t, ast.Name) and t.id == 'PARAMETER_NAMES' for t in node.targets))
    assert tuple(ast.literal_eval(names)) == tuple(p.name for p in PARAMETERS)
    assert 'def generate_launch_description' in source
    # the defaults it reads: the installed parameter file has every parameter
    params = yaml.safe_load((config_dir() / 'excavator_sim.yaml').read_text())['/**/excavator_sim']['ros__parameters']
    assert set(params) == {p.name for p in PARAMETERS}
    # each default as launch-argument text reads back (as launch_ros reads it: YAML, strings kept) unchanged
    helper = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == '_yaml_text')
    scope: dict = {'yaml': yaml}
    exec(compile(ast.Module(body=[helper], type_ignores=[]), 'excavator_sim.launch.py', 'exec'), scope)
    for name, value in params.items():
        text = scope['_yaml_text'](value)
        assert '\n' not in text, name
        back = text if isinstance(value, str) else yaml.safe_load(text)
        assert yaml.safe_dump(back) == yaml.safe_dump(value), name     # (NaN != NaN: compare as YAML)


def hidden_rclpy_env(tmp_path: Path) -> dict[str, str]:
    (tmp_path / 'sitecustomize.py').write_text("import sys\nsys.modules['rclpy'] = None   # as if not installed\n")
    return {**os.environ, 'PYTHONPATH': os.pathsep.join([str(tmp_path), os.environ.get('PYTHONPATH', '')])}


@pytest.mark.parametrize('program', ['excavator_sim', 'excavator_commander', 'excavator_controller'])
def test_without_rclpy_the_ros_programs_say_so_in_one_line(tmp_path, program):
    script = shutil.which(program, path=str(Path(sys.executable).parent))
    if script is None:
        pytest.skip(f'{program} is not installed beside {sys.executable}')
    run = subprocess.run([script], capture_output=True, text=True, env=hidden_rclpy_env(tmp_path), timeout=120)
    assert run.returncode == 1
    assert run.stdout == ''
    (line,) = run.stderr.splitlines()
    assert line.startswith(f"{program}: ROS 2 is not installed here (no module 'rclpy')")
    assert 'excavator_dynamics[ros]' in line


def _published_topics() -> dict[str, str]:
    from excavator_dynamics.recording import topics as tp
    return {tp.resolve(t.name): t.msgtype for t in tp.TOPICS} | {'/tf_static': 'tf2_msgs/msg/TFMessage'}


def _field_exists(msgtype: str, path: str) -> bool:
    """Whether a Foxglove message path like ``wrench.force.x`` or ``position[0]`` names a field of msgtype."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_KILTED)
    for part in path.split('.'):
        if msgtype not in store.fielddefs:
            return False
        fields = dict(store.fielddefs[msgtype][1])
        name = part.split('[')[0]
        if name not in fields:
            return False
        kind, desc = fields[name]
        if kind.name in ('ARRAY', 'SEQUENCE'):      # position[0]: an element
            kind, desc = desc[0]
        msgtype = desc if kind.name == 'NAME' else ''
    return True


def test_viewer_configs_show_topics_and_fields_the_node_publishes():
    topics = _published_topics()
    rviz = yaml.safe_load((ROOT / 'rviz/excavator.rviz').read_text())['Visualization Manager']
    assert rviz['Global Options']['Fixed Frame'] == 'odom'
    shown = [d['Topic']['Value'] if 'Topic' in d else d.get('Description Topic', {}).get('Value')
             for d in rviz['Displays']]
    assert {'/robot_description', '/excavator_sim/terrain', '/excavator_sim/bucket_tip_wrench'} <= set(shown)
    assert set(filter(None, shown)) <= set(topics)
    import json
    layout = json.loads((ROOT / 'foxglove/excavator_layout.json').read_text())
    paths = [p['value'] for cfg in layout['configById'].values() for p in cfg.get('paths', [])]
    assert len(paths) == 4 + 3 + 3 + 3     # joints, cylinder lengths and forces, tip force
    for path in paths:
        topic, field = path.split('.', 1)
        assert topic in topics and _field_exists(topics[topic], field), path


def test_every_package_the_launch_file_starts_is_an_exec_depend():
    """Issue 21: the launch file starts rviz2 (rviz:=true), which package.xml did not declare."""
    import re
    catkin_pkg = pytest.importorskip('catkin_pkg.package')
    launched = set(re.findall(r"package='([^']+)'", (ROOT / 'launch' / 'excavator_sim.launch.py').read_text()))
    declared = {d.name for d in catkin_pkg.parse_package(str(ROOT / 'package.xml')).exec_depends}
    assert launched and launched - {PACKAGE} <= declared, launched - declared


def test_the_suites_two_workers_draw_ros_domains_from_disjoint_halves(tmp_path):
    """``make test`` runs pytest-xdist's two workers; conftest.py gives each its own half of
    $EXCAVATOR_TEST_DOMAINS, so two tests running at once never share a ROS domain."""
    shutil.copy(Path(__file__).with_name('conftest.py'), tmp_path / 'conftest.py')
    seen = tmp_path / 'seen'
    (tmp_path / 'test_probe.py').write_text(
        'import os\n' + ''.join(
            f'def test_{i}(ros_domain_id):\n'
            f'    with open({str(seen)!r}, "a") as f:\n'
            '        f.write(f"{os.environ[\'PYTEST_XDIST_WORKER\']} {os.environ[\'EXCAVATOR_TEST_DOMAINS\']} '
            '{ros_domain_id}\\n")\n' for i in range(8)))
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTEST_XDIST_')}   # this worker's own
    env['EXCAVATOR_TEST_DOMAINS'] = '60-69'
    out = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-n', '2', '-p', 'no:cacheprovider', str(tmp_path)],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    rows = [line.split() for line in seen.read_text().splitlines()]
    assert len(rows) == 8
    shares = {worker: share for worker, share, _ in rows}
    assert shares == {'gw0': '60-64', 'gw1': '65-69'}, rows
    for _, share, domain in rows:
        lo, hi = (int(v) for v in share.split('-'))
        assert lo <= int(domain) <= hi, rows
