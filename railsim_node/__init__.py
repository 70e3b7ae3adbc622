"""railsim: a ROS 2 simulator of what a flat wheel does to a railway track."""

__version__ = "0.1.0"
