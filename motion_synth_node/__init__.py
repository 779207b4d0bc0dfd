"""Real-time human motion synthesis for ROS 2 with an Attention WGAN-GP.

ROS at the edges: ``skeleton``, ``data``, ``models``, ``training``,
``synthesizer`` and ``evaluation`` import no rclpy; ``node`` and
``seed_publisher`` are thin ROS adapters on top of them.
"""

__version__ = '0.1.0'
