"""ssrl_ros: ROS 2 nodes wrapping ssrl_core (simulator, recorder)."""
