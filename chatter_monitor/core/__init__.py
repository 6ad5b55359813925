"""Foundations shared by every layer: errors, YAML loading, progress reporting (no numpy physics, no ROS)."""
