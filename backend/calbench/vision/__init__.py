"""Camera model, detectors, intrinsics, stereo, triangulation, rendering and sphere finding."""
