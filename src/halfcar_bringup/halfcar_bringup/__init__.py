"""The run path, metrics, studies, reports and the ``halfcar`` CLI; launch files, ROS launchers."""
