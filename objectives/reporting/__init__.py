"""Outputs for people: learning curves (CSV, PNG) and rendered rollouts (PNG strip, GIF)."""
