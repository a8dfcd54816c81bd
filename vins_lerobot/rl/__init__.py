"""VINS+RL (Algorithm 3): value iteration on V and M with environment interaction."""
