"""A colcon build of a workspace holding robot_2r installs what `ros2 run` and users expect.

The package sources (the files git knows, tracked or new, or a copy without the virtualenv and
the build products when git is not there) are copied into a temporary workspace `src/robot_2r`
and built with the colcon of this environment (colcon-core, colcon-ros and the extensions of
requirements.txt). Then:

- colcon sees an ament_python package (colcon-ros read package.xml);
- every executable is installed under install/robot_2r/lib/robot_2r, executable;
- the configuration (robot_2r.yaml and every scenario file) under share/robot_2r/config, the
  manifest under share/robot_2r and the ament index marker under share/ament_index;
- an installed executable runs from the install, with PYTHONPATH as colcon's environment hooks
  set it: `plant --ros-args -p dt:=-1.0` is refused with exit code 2 and one line naming
  plant.dt, and `robot-2r-sim --help` works after sourcing install/local_setup.sh.

colcon missing is a failure, not a skip: requirements.txt installs it, and CI must run this.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'robot_2r'
EXECUTABLES = ['plant', 'trajectory_generator', 'impedance_controller', 'contact_emulator',
               'bag_recorder', 'robot-2r-sim', 'robot-2r-analyze', 'robot-2r-replay', 'robot-2r-recover']
COLCON = Path(sys.executable).parent / 'colcon'
BUILD_TIMEOUT = 180  # seconds; the build takes about 2 s here
RUN_TIMEOUT = 60
EXCLUDED = {'.venv', '.venv-kilted', 'build', 'install', 'log', '.git', '__pycache__', '.pytest_cache', 'out'}


def _source_files() -> list[Path]:
    """The package's files, relative to the repository: what git tracks plus new files it does
    not ignore (so work not yet committed is built too), or, without git, everything but the
    virtualenv, build products and caches."""
    try:
        out = subprocess.run(
            ['git', 'ls-files', '-z', '--cached', '--others', '--exclude-standard'],
            cwd=REPO, capture_output=True, check=True, timeout=30).stdout
        files = [Path(p) for p in out.decode().split('\0') if p]
    except (OSError, subprocess.SubprocessError):
        files = [p.relative_to(REPO) for p in REPO.rglob('*') if p.is_file()]
    return [f for f in files
            if not (set(f.parts) & EXCLUDED or f.parts[0].endswith('.egg-info'))
            and (REPO / f).is_file()]  # a tracked file deleted in the work tree is skipped


def _tail(text: str, lines: int = 60) -> str:
    return '\n'.join(text.splitlines()[-lines:])


def _colcon_env(home: Path) -> dict[str, str]:
    env = dict(os.environ)
    env['COLCON_HOME'] = str(home)  # no user defaults or mixins
    env.pop('COLCON_DEFAULTS_FILE', None)
    env.pop('COLCON_LOG_PATH', None)
    return env


@pytest.fixture(scope='module')
def workspace(tmp_path_factory) -> Path:
    if not COLCON.is_file():
        pytest.fail(f'colcon is not installed in this environment ({COLCON} missing): '
                    f'{sys.executable} -m pip install -r requirements.txt')
    ws = tmp_path_factory.mktemp('colcon_ws')
    src = ws / 'src' / PACKAGE
    for rel in _source_files():
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / rel, src / rel)
    assert (src / 'package.xml').is_file() and (src / 'setup.py').is_file()
    env = _colcon_env(ws / 'colcon_home')

    listed = subprocess.run([str(COLCON), 'list', '--base-paths', 'src'], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=RUN_TIMEOUT)
    assert listed.returncode == 0, f'colcon list failed:\n{listed.stdout}\n{listed.stderr}'
    ws_list = listed.stdout

    try:
        build = subprocess.run([str(COLCON), 'build', '--base-paths', 'src'], cwd=ws, env=env,
                               capture_output=True, text=True, timeout=BUILD_TIMEOUT)
    except subprocess.TimeoutExpired as err:
        pytest.fail(f'colcon build did not finish in {BUILD_TIMEOUT} s:\n'
                    f'{_tail(err.stdout.decode() if isinstance(err.stdout, bytes) else err.stdout or "")}')
    if build.returncode != 0:
        logs = ''.join(p.read_text(errors='replace')
                       for p in sorted((ws / 'log').glob('latest_build/*/std*.log')))
        pytest.fail(f'colcon build failed ({build.returncode}):\n{_tail(build.stdout)}\n'
                    f'{_tail(build.stderr)}\n{_tail(logs)}')
    (ws / 'colcon_list.txt').write_text(ws_list)
    return ws


def _prefix(ws: Path) -> Path:
    return ws / 'install' / PACKAGE


def _hook_environment(prefix: Path) -> dict[str, str]:
    """os.environ with the package's environment hooks applied the way colcon's local_setup
    applies them: share/<pkg>/package.dsv names hook .dsv files whose `prepend-non-duplicate;
    VAR;PATH` lines prepend prefix/PATH to VAR."""
    env = dict(os.environ)
    pkg_dsv = prefix / 'share' / PACKAGE / 'package.dsv'
    assert pkg_dsv.is_file(), f'{pkg_dsv} missing'
    for line in pkg_dsv.read_text().splitlines():
        kind, _, hook = line.partition(';')
        if kind != 'source' or not hook.endswith('.dsv'):
            continue
        for entry in (prefix / hook).read_text().splitlines():
            parts = entry.split(';')
            if len(parts) != 3 or not parts[0].startswith('prepend'):
                continue
            _, var, rel = parts
            value = str(prefix / rel) if rel else str(prefix)
            old = [p for p in env.get(var, '').split(os.pathsep) if p and p != value]
            env[var] = os.pathsep.join([value] + old)
    return env


def test_colcon_sees_an_ament_python_package(workspace):
    listing = (workspace / 'colcon_list.txt').read_text()
    assert f'{PACKAGE}\tsrc/{PACKAGE}\t(ros.ament_python)' in listing, listing


@pytest.mark.parametrize('name', EXECUTABLES)
def test_executable_installed_under_lib(workspace, name):
    exe = _prefix(workspace) / 'lib' / PACKAGE / name
    assert exe.is_file(), f'{exe} missing; lib/{PACKAGE} holds ' \
        f'{sorted(p.name for p in exe.parent.glob("*")) if exe.parent.is_dir() else "nothing"}'
    assert os.access(exe, os.X_OK), f'{exe} is not executable'
    assert exe.read_text().startswith('#!'), f'{exe} has no interpreter line'


def test_config_installed_under_share(workspace):
    config = _prefix(workspace) / 'share' / PACKAGE / 'config'
    expected = sorted(p.name for p in (REPO / 'config').glob('*.yaml'))
    assert 'robot_2r.yaml' in expected and 'free.yaml' in expected
    installed = sorted(p.name for p in config.glob('*.yaml')) if config.is_dir() else []
    assert installed == expected
    for name in expected:
        assert (config / name).read_bytes() == (REPO / 'config' / name).read_bytes(), name


def test_manifest_and_ament_index_marker_installed(workspace):
    share = _prefix(workspace) / 'share'
    manifest = share / PACKAGE / 'package.xml'
    assert manifest.is_file()
    assert manifest.read_bytes() == (REPO / 'package.xml').read_bytes()
    assert (share / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()


def test_hooks_put_the_installed_package_first(workspace):
    prefix = _prefix(workspace)
    env = _hook_environment(prefix)
    assert str(prefix) in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    probe = subprocess.run(
        [sys.executable, '-c', 'import robot_2r.nodes.plant as m; print(m.__file__)'],
        cwd=workspace, env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT)
    assert probe.returncode == 0, probe.stderr
    assert Path(probe.stdout.strip()).is_relative_to(prefix), \
        f'robot_2r imported from {probe.stdout.strip()}, not from {prefix}'


def test_installed_plant_refuses_a_bad_step_with_exit_2(workspace):
    prefix = _prefix(workspace)
    exe = prefix / 'lib' / PACKAGE / 'plant'
    run = subprocess.run([str(exe), '--ros-args', '-p', 'dt:=-1.0'], cwd=workspace,
                         env=_hook_environment(prefix), capture_output=True, text=True,
                         timeout=RUN_TIMEOUT)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2, f'exit {run.returncode}\n{run.stdout}\n{run.stderr}'
    assert 'Traceback' not in run.stderr + run.stdout, run.stderr
    assert len(lines) == 1 and 'plant.dt' in lines[0], run.stderr


def test_installed_sim_help_after_sourcing_local_setup(workspace):
    install = workspace / 'install'
    exe = install / PACKAGE / 'lib' / PACKAGE / 'robot-2r-sim'
    script = '. "$1/local_setup.sh" && printf "%s\\n" "$PYTHONPATH" && exec "$2" --help'
    run = subprocess.run(['sh', '-c', script, 'sh', str(install), str(exe)], cwd=workspace,
                         capture_output=True, text=True, timeout=RUN_TIMEOUT)
    assert run.returncode == 0, f'exit {run.returncode}\n{run.stdout}\n{run.stderr}'
    pythonpath, _, usage = run.stdout.partition('\n')
    assert any(Path(p).is_relative_to(install / PACKAGE) for p in pythonpath.split(os.pathsep)), \
        pythonpath
    assert usage.startswith('usage: robot-2r-sim'), run.stdout
    for option in ('--scenario', '--duration', '--bag', '--mode', '--real-time', '--params-file'):
        assert option in usage, option
