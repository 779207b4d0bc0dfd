"""ament_python build for motion_synth_node (colcon build, or pip install into a venv)."""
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


class EditableWheelWithDataFiles(editable_wheel):
    """`pip install -e .` that also installs data_files (launch/, config/, lib/ wrappers).

    setuptools' editable wheel asks the distribution for ``has_data()``, which
    does not exist (it is ``has_data_files()``), so data_files are silently
    skipped; ROS look-ups (ament index, share/, lib/<package>/) need them.
    """

    def _run_install(self, category):
        if category == 'data' and self.distribution.has_data_files():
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
        # Executables where `ros2 run` and launch_ros look: lib/<package>/ under
        # the prefix. colcon also writes the console scripts there (setup.cfg);
        # a pip install into a venv gets these interpreter-locating wrappers.
        ('lib/' + PACKAGE, ['scripts/motion_synth_node', 'scripts/seed_publisher', 'scripts/motion-synth']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='motion_synth_node developers',
    maintainer_email='dev@motion-synth.local',
    description='Real-time human motion synthesis for ROS 2 (Attention WGAN-GP).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'motion_synth_node = motion_synth_node.node:main',
            'seed_publisher = motion_synth_node.seed_publisher:main',
            'motion-synth = motion_synth_node.cli:main',
        ],
    },
)
