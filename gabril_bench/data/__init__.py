"""Demonstration data: the in-memory :class:`DemoSet` and readers/writers for the on-disk formats.

Importing this package stays light (numpy only): torch, cv2 and ale-py load inside the functions
that need them.
"""

from .atari_head import read_atari_head
from .demos import DemoSet
from .gabril_atari import (
    find_gabril_atari,
    gabril_atari_path,
    read_gabril_atari,
    require_gabril_atari,
    write_gabril_atari,
)
from .gabril_carla import gabril_carla_episode_dir, read_gabril_carla, write_gabril_carla_episode
from .roots import data_root
from .safe_load import atomic_save, load_array_dict, safe_load

__all__ = [
    "DemoSet", "data_root", "safe_load", "load_array_dict", "atomic_save",
    "read_gabril_atari", "write_gabril_atari", "gabril_atari_path", "find_gabril_atari", "require_gabril_atari",
    "read_gabril_carla", "write_gabril_carla_episode", "gabril_carla_episode_dir",
    "read_atari_head",
]
