"""Frames, SE(3) transforms, rotations and rigid fits (numpy only)."""
