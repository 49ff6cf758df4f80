"""Half-car plant: parameters, equations of motion, RK4 stepping (ROS-free core)."""
