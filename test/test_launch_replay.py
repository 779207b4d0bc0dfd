"""launch_testing: launch/replay.launch.py plays a bag into the node and records its output, then ends.

Skips cleanly where launch_testing / launch_ros are not installed (the pip venv);
test_bag_live.py runs the same chain (play --clock, the node on sim time, record) as processes.
"""
import os
import tempfile
import unittest
from pathlib import Path

import pytest

pytest.importorskip('launch_testing')
pytest.importorskip('launch_ros')

import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402

from launch import LaunchDescription  # noqa: E402
from motion_synth_node.bag.evaluate import evaluate_bag  # noqa: E402
from motion_synth_node.bag.export import export_clips  # noqa: E402
from motion_synth_node.data import load_clips  # noqa: E402
from motion_synth_node.synthesizer import load_synthesis_predictor  # noqa: E402

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'replay.launch.py'
CHECKPOINT = os.environ.get('MOTION_SYNTH_TEST_CHECKPOINT', '')
WORK = Path(tempfile.mkdtemp(prefix='replay_launch_'))


@pytest.mark.launch_test
def generate_test_description():
    walk = next(c for c in load_clips(['pybullet']) if c.take == '0walk_forward')
    source = export_clips([walk], WORK / 'walk.bag', min_seconds=6.0, start_s=1000.0, joint_states=False).path
    include = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(LAUNCH_FILE)),
        launch_arguments={'bag': str(source), 'out': str(WORK / 'replayed.bag'),
                          'checkpoint': CHECKPOINT}.items())
    return LaunchDescription([include, launch_testing.actions.ReadyToTest()]), {}


class TestReplayLaunch(unittest.TestCase):
    """The launch ends by itself once the bag is played."""

    def test_the_player_finishes(self, proc_info, proc_output):
        proc_output.assertWaitFor('played 181 messages', timeout=120, stream='stdout')


@launch_testing.post_shutdown_test()
class TestReplayedBag(unittest.TestCase):
    """Every process exits cleanly and the recorded bag scores the node's output."""

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0])

    def test_recording_is_scored(self):
        results = evaluate_bag(WORK / 'replayed.bag', load_synthesis_predictor(CHECKPOINT), WORK / 'eval')
        self.assertGreater(results['recorded_output']['stream']['scored'], 100)
        self.assertGreater(results['predictions']['scored'], 2)
