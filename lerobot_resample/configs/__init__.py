"""Configs of the commands whose settings the library itself reads (as `lerobot.configs` does)."""
