"""ROS 2 nodes: thin adapters over the ROS-free core (one module per node)."""
