"""Hardware adapters: the Robot and StereoCamera protocols, the simulator and real drivers."""
