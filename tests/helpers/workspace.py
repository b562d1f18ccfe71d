"""Build the workspace with colcon and describe what it installs.

Used by the packaging tests and by node tests that start executables from ``install/``.
One build serves a whole pytest session through the ``colcon_install`` fixture
(tests/conftest.py).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
import os
from pathlib import Path
import subprocess
import sys

REPO_ROOT = Path(__file__).resolve().parents[2]
SRC_DIR = REPO_ROOT / 'src'
#: Bound of a subprocess of the packaging tests [s], and of a colcon build (several times
#: it): generous, so that only a hang fails, not a machine busy with other work.
PROCESS_TIMEOUT_S = 300.0
BUILD_TIMEOUT_S = 900.0

PACKAGES = (
    'beam_msgs_py',
    'beam_plant',
    'beam_estimation',
    'beam_control',
    'beam_daq_bridge',
    'beam_bringup',
)


class ColconBuildError(RuntimeError):
    """``colcon build`` failed; the message carries the tail of its output."""


def package_dirs() -> dict[str, Path]:
    """Every package under src/ (a folder with a package.xml), by folder name."""
    return {p.parent.name: p.parent for p in sorted(SRC_DIR.glob('*/package.xml'))}


def console_scripts(package: str) -> dict[str, str]:
    """The ``console_scripts`` of ``src/<package>/setup.py``: executable name -> target.

    Read from the setup.py syntax tree, so it needs no build and runs no code.
    """
    tree = ast.parse((SRC_DIR / package / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'entry_points':
            entry_points = ast.literal_eval(node.value)
            scripts = {}
            for spec in entry_points.get('console_scripts', []):
                name, target = (part.strip() for part in spec.split('=', 1))
                scripts[name] = target
            return scripts
    return {}


def colcon_executable() -> Path:
    """The colcon of the interpreter running the tests (``.venv/bin/colcon``)."""
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists():
        raise FileNotFoundError(f'{colcon} not found: run `make setup`')
    return colcon


@dataclass(frozen=True)
class ColconWorkspace:
    """Where a colcon build put its build, install and log folders."""

    build: Path
    install: Path
    log: Path

    def executable(self, package: str, name: str) -> Path:
        """install/<package>/lib/<package>/<name>, where ``ros2 run`` looks."""
        return self.install / package / 'lib' / package / name

    def environment(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """``base`` (default: os.environ) after sourcing install/setup.bash.

        Gives AMENT_PREFIX_PATH and PYTHONPATH as a ROS user's shell would have them, for
        starting installed executables with subprocess.
        """
        env = dict(os.environ if base is None else base)
        completed = subprocess.run(
            ['bash', '-c', 'source "$0/setup.bash" && env -0', str(self.install)],
            env=env, capture_output=True, check=True, timeout=PROCESS_TIMEOUT_S)
        pairs = (item.split('=', 1) for item in completed.stdout.decode().split('\0') if item)
        return {key: value for key, value in pairs}


def build_workspace(base: Path, *, symlink_install: bool = True,
                    timeout_s: float = BUILD_TIMEOUT_S) -> ColconWorkspace:
    """Run ``colcon build`` on src/ with build, install and log folders under ``base``.

    Runs from the repository root, so colcon reads its colcon.meta. Raises
    ColconBuildError if colcon fails.
    """
    workspace = ColconWorkspace(build=base / 'build', install=base / 'install', log=base / 'log')
    command = [
        str(colcon_executable()), '--log-base', str(workspace.log),
        'build', '--base-paths', str(SRC_DIR),
        '--build-base', str(workspace.build), '--install-base', str(workspace.install),
        '--event-handlers', 'console_cohesion+', 'desktop_notification-',
    ]
    if symlink_install:
        command.append('--symlink-install')
    env = dict(os.environ)
    # Keep user-level colcon defaults and mixins out of the build.
    env['COLCON_HOME'] = str(base / 'colcon_home')
    completed = subprocess.run(
        command, cwd=REPO_ROOT, env=env, stdin=subprocess.DEVNULL, capture_output=True,
        text=True, timeout=timeout_s)
    if completed.returncode != 0:
        output = (completed.stdout + completed.stderr)[-6000:]
        raise ColconBuildError(
            f'colcon build exited {completed.returncode}:\n{" ".join(command)}\n{output}')
    return workspace
