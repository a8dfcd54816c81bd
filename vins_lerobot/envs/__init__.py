"""The task families (fetch.py, metaworld.py), their registry (tasks.py) and LeRobot env types (lerobot_config.py):
import the module you need; this package loads none of them."""
