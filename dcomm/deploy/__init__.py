"""Execution of trained runs: each agent alone with its observation, messages as framed bytes."""
