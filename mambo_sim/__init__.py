"""mambo-sim: a MuJoCo testbed for the bounded UDE control of a SLAM-equipped Parrot Mambo."""

__version__ = "0.1.0"
