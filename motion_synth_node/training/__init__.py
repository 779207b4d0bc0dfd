"""Training of the Attention WGAN-GP, its ablations and the LSTM baseline (ROS-free).

``motion-synth train CONFIG.yaml`` (see :mod:`motion_synth_node.training.cli`).
"""
