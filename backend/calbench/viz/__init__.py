"""The viewer layer: the viser 3D scene (scene, arm, view), the plotly figures (figures) and
the predicted-vs-measured image overlay (overlay).

Below store/workflow/api and above the math: it takes arrays and small dataclasses from
geometry, vision, robot and solve and draws them; it never reads files, settings or the store.
"""
