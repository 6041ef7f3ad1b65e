"""Target detectors: pixel features in the order of their target's `object_points()`."""
