"""Half-car plant: parameters, equations of motion, RK4 stepping (ROS-free core)."""

from halfcar_plant.node_python import move_to_numba as _move_to_numba

_move_to_numba()
