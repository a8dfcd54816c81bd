"""Rerun replay of demonstration episodes and policy rollouts, and value maps of V."""
