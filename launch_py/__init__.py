"""Our launcher (ROS launch is not installable here): graphs of nodes as OS processes."""
