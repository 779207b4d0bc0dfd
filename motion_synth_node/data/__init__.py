"""The motion data layer (ROS-free): clips from mocap files, preprocessing, windows, splits.

- :class:`Clip`: positions (T, J, 3) metres, REP-103 (x forward, y left, z up).
- :func:`load_clips`: DeepMimic ``.txt``, ``.bvh``, ``.csv``/``.npz`` + skeleton JSON.
- :func:`pybullet_clip_paths`: the humanoid clips shipped with pybullet.
- ``canonical`` (heading frames), ``normalization``, ``timeline`` (resampling),
  ``windows``, ``splits``, ``prepared`` (what training reads).
"""
from motion_synth_node.data.clip import Clip
from motion_synth_node.data.deepmimic import pybullet_clip_paths
from motion_synth_node.data.loaders import expand_sources, load_clip, load_clips

__all__ = ['Clip', 'expand_sources', 'load_clip', 'load_clips', 'pybullet_clip_paths']
