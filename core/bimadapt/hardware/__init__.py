"""What the cell is made of, as data: the laser profilers' specs (profiler.py) and the robot's
URDF model (robot.py). Below model/ and sense/, which both read them; imports only errors and frames."""
