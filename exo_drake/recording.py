"""Meshcat recordings exported as self-contained HTML (opens offline)."""

from __future__ import annotations

from pathlib import Path

from exo_drake.simulation import write_whole


def make_meshcat(camera_xyz=(0.0, -1.6, -0.25), target_xyz=(0.0, 0.0, -0.3)):
    """A Meshcat server bound to localhost only, on a free port (never every interface).

    The camera looks at the sagittal (x-z) plane of the limb models from the side; the grid is
    hidden so that the limb stands out.
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetCameraPose(camera_xyz, target_xyz)
    return meshcat


def start_recording(visualizer):
    """Starts recording frames on a ``MeshcatVisualizer`` (not on the Meshcat itself)."""
    visualizer.StartRecording(set_transforms_while_recording=False)


def write_recording(visualizer, meshcat, path: str | Path) -> Path:
    """Stops the recording, publishes it and writes ``meshcat.StaticHtml()`` to ``path``."""
    visualizer.StopRecording()
    visualizer.PublishRecording()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_whole(path, meshcat.StaticHtml())
    return path
