"""Example policies for docs/policies.md: short, complete policies to copy from.

Run one with ``linecal bench --policies linecal_env.policies.examples.geometric:GeometricServo``.
"""
