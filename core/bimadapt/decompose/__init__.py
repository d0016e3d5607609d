"""What the robot expects to see: designed sections at a station, visible surfaces for a sensor pose."""
