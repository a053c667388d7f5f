"""ssrl_core: continual offline RL (SS-RL) algorithms, task families and datasets.

Nothing in this package imports ROS; the nodes in ``ssrl_ros`` wrap these objects.
"""

__version__ = "0.1.0"
