"""ament_python build for motion_synth_node (colcon build, or pip install into a venv)."""
import sys
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.editable_wheel import editable_wheel

PACKAGE = 'motion_synth_node'
HERE = Path(__file__).parent


def tree(folder, pattern='*'):
    """Return data_files entries installing ``folder`` under share/<package>/."""
    entries = {}
    for path in sorted((HERE / folder).rglob(pattern)):
        if path.is_file() and '__pycache__' not in path.parts:
            rel = path.relative_to(HERE)
            entries.setdefault(str(Path('share', PACKAGE, rel.parent)), []).append(str(rel))
    return list(entries.items())


# The executables `ros2 run` and launch_ros start (<prefix>/lib/<package>/<name>).
ROS_EXECUTABLES = {
    'motion_synth_node': 'motion_synth_node.node:main',
    'seed_publisher': 'motion_synth_node.seed_publisher:main',
    'motion-synth': 'motion_synth_node.cli:main',   # bag play/record in replay.launch.py
}


class EditableWheelWithDataFiles(editable_wheel):
    """`pip install -e .`: also install data_files and lib/<package>/ executables.

    setuptools' editable wheel asks the distribution for ``has_data()``, which
    does not exist (it is ``has_data_files()``), so data_files are silently
    skipped; ROS look-ups (ament index, share/, lib/<package>/) need them.
    A wheel puts console scripts in bin/ only, so this route also writes the
    same console scripts into lib/<package>/, run by this interpreter. colcon
    (either build mode) installs them there itself, through setup.cfg.
    """

    def _run_install(self, category):
        if category == 'data' and self.distribution.has_data_files():
            lib = HERE.resolve() / 'build' / 'lib_executables'
            lib.mkdir(parents=True, exist_ok=True)
            for name, target in ROS_EXECUTABLES.items():
                module, function = target.split(':')
                (lib / name).write_text(f'#!{sys.executable}\n'
                                        f'import sys\nfrom {module} import {function}\n'
                                        f"if __name__ == '__main__':\n    sys.exit({function}())\n")
                (lib / name).chmod(0o755)
            self.distribution.data_files.append(
                ('lib/' + PACKAGE, [str(lib / name) for name in ROS_EXECUTABLES]))
            self.run_command('install_data')
            return
        super()._run_install(category)


setup(
    cmdclass={'editable_wheel': EditableWheelWithDataFiles},
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE: ['pretrained/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        *tree('launch'),
        *tree('config'),
    ],
    install_requires=['setuptools'],
    # colcon test runs pytest (not unittest) only when pytest is a test dependency
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='motion_synth_node developers',
    maintainer_email='dev@motion-synth.local',
    description='Real-time human motion synthesis for ROS 2 (Attention WGAN-GP).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            *(f'{name} = {target}' for name, target in ROS_EXECUTABLES.items()),
        ],
    },
)
