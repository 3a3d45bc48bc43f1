"""Discovery shim: LeRobot's `register_third_party_plugins()` imports this package by its
distribution name; importing it registers every LeRobot type that lerobot-resample defines."""

from lerobot_resample import register_lerobot_types

register_lerobot_types()
