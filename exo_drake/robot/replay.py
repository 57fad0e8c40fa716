"""Meshcat recordings drawn from a run's logs, after the run: the same for every form of a loop.

A recording made while simulating needs the simulated plant wired to a ``SceneGraph`` and a
visualiser publishing between the loop's events; a compiled loop (``exo_drake.compiler``) has
neither. ``record_logged_motion`` draws instead the logged joint angles of each limb on
geometry-only copies of the limbs (``MultibodyPositionToGeometryPose``), one frame every
1 / ``fps`` s, the angles linearly interpolated between the logged samples, and writes the
recording as self-contained HTML (``exo_drake.recording.write_recording``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from exo_drake.recording import start_recording, write_recording
from exo_drake.robot.plants import URDF_STYLES, TwoLinkParams, two_link_urdf


@dataclasses.dataclass(frozen=True)
class LoggedLimb:
    """One limb to draw: its model, its URDF style (``plants.URDF_STYLES``), and its joint
    angles (rad), one row per joint, one column per time of ``times``."""

    params: TwoLinkParams
    style: str
    angles: np.ndarray
    name: str = ""
    """A distinct model name when two limbs share ``params`` (default: params.name + style)."""


def _add_limb(builder, scene_graph, limb: LoggedLimb):
    plant = MultibodyPlant(0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    name = limb.name or f"{limb.params.name}_{limb.style}"
    Parser(plant).AddModelsFromString(two_link_urdf(
        dataclasses.replace(limb.params, name=name), limb.style), "urdf")
    plant.Finalize()
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(plant))
    builder.Connect(to_pose.get_output_port(),
                    scene_graph.get_source_pose_port(plant.get_source_id()))
    return plant, to_pose


def record_logged_motion(meshcat, times, limbs: list[LoggedLimb], path: str | Path,
                         fps: float = 30.0) -> Path:
    """Draws ``limbs`` at their logged angles on ``meshcat``, one frame per 1 / ``fps`` s from
    the first to the last of ``times`` (s), and writes the recording to ``path`` (module
    docstring)."""
    times = np.asarray(times, float)
    if times.ndim != 1 or times.size < 2 or np.any(np.diff(times) <= 0):
        raise ValueError(f"times must be at least 2 increasing sample times, got {times.size}")
    if not fps > 0:
        raise ValueError(f"fps={fps!r} must be positive")
    for limb in limbs:
        if limb.style not in URDF_STYLES:
            raise ValueError(f"style={limb.style!r}: allowed are {URDF_STYLES}")
        if np.shape(limb.angles) != (2, times.size):
            raise ValueError(f"{limb.params.name}: angles of shape {np.shape(limb.angles)}, "
                             f"expected (2, {times.size}) (2 joints by the times)")
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    drawn = [_add_limb(builder, scene_graph, limb) for limb in limbs]
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                                MeshcatVisualizerParams(publish_period=1 / fps))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    start_recording(visualizer)
    for t in np.arange(times[0], times[-1] + 0.5 / fps, 1.0 / fps):
        t = min(t, times[-1])
        context.SetTime(t)
        for limb, (_, to_pose) in zip(limbs, drawn):
            to_pose.get_input_port().FixValue(to_pose.GetMyMutableContextFromRoot(context), [
                np.interp(t, times, row) for row in limb.angles])
        diagram.ForcedPublish(context)
    return write_recording(visualizer, meshcat, path)
