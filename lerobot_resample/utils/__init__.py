"""Helpers every layer uses: atomic file writes, phase timers, checkpoint paths and path flags."""
