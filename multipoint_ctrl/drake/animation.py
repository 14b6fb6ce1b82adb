"""Offline Meshcat animations: recorded joint trajectories of one or more arms as a static HTML page.

Each trajectory gets its own copy of the arm (a model instance, its base placed side by side);
obstacles are drawn for each copy. Drake's ``Meshcat.StaticHtml()`` inlines the viewer, so the
page opens without a network.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from ..errors import InputError

__all__ = ["write_animation_html", "get_meshcat"]

_log = logging.getLogger(__name__)
_MESHCAT: Meshcat | None = None


def get_meshcat() -> Meshcat:
    """One Meshcat server per process (each ``Meshcat()`` opens a port), cleared for reuse."""
    global _MESHCAT
    if _MESHCAT is None:
        _MESHCAT = Meshcat()
    _MESHCAT.Delete()
    _MESHCAT.DeleteRecording()
    return _MESHCAT


def write_animation_html(
    path: str | Path,
    urdf_path: str | Path | None,
    trajectories: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    base_link: str = "base_link",
    package_map: Mapping[str, str | Path] | None = None,
    spacing: Sequence[float] = (0.0, 1.4, 0.0),
    add_scene: Callable[[MultibodyPlant, RigidTransform], object] | None = None,
    frame_rate: float = 30.0,
    camera: tuple[Sequence[float], Sequence[float]] | None = None,
    urdf_text: str | None = None,
) -> Path:
    """Write an HTML animation of ``trajectories`` (``{label: (t (N,), q (N, m))}``) to ``path``.

    Args:
        path: the HTML file to write.
        urdf_path: the arm's URDF (unused where ``urdf_text`` is given).
        trajectories: ``{label: (t (N,) [s], q (N, m) [rad])}``, one copy of the arm each.
        base_link: the link welded to the world (at ``k * spacing`` for the k-th trajectory).
        package_map: ``{package name: folder}`` entries for ``package://`` URIs.
        spacing: the offset between the bases of successive copies [m].
        add_scene: ``add_scene(plant, X_WB)`` registers obstacles (visual geometry on the world body)
            for the copy of the arm whose base is at ``X_WB`` (a ``RigidTransform``); called before
            ``Finalize``.
        frame_rate: samples per second of the recording [Hz].
        camera: ``(camera position, target position)`` in the world [m]; default: Meshcat's view.
        urdf_text: the URDF as text, parsed instead of the file ``urdf_path`` (e.g.
            ``drake.plant.urdf_for_drake(robot)``, where locked joints such as the Panda's fingers
            are fixed, so that ``q`` has the robot's ``nq`` entries); package URIs resolve through
            ``package_map``.

    Returns:
        ``path``, as a Path.

    Raises:
        InputError: no trajectories, or one whose shape does not fit the arm.
    """
    if not trajectories:
        raise InputError("trajectories: expected at least one (t, q) pair, got none")
    builder = DiagramBuilder()
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    builder.AddSystem(plant)
    builder.AddSystem(scene_graph)
    source_id = plant.RegisterAsSourceForSceneGraph(scene_graph)
    builder.Connect(plant.get_geometry_pose_output_port(), scene_graph.get_source_pose_port(source_id))
    builder.Connect(scene_graph.get_query_output_port(), plant.get_geometry_query_input_port())
    parser = Parser(plant)
    parser.SetAutoRenaming(True)
    for name, folder in (package_map or {}).items():
        parser.package_map().Add(name, Path(folder))
    instances = []
    for k in range(len(trajectories)):
        if urdf_text is not None:
            (instance,) = parser.AddModelsFromString(urdf_text, "urdf")
        elif urdf_path is not None:
            (instance,) = parser.AddModels(Path(urdf_path))
        else:
            raise InputError("urdf_path, urdf_text: expected a URDF file or text, got neither")
        p_WB: Any = np.asarray(spacing, dtype=float) * k  # Any: pydrake's stubs match no numpy array
        X_WB = RigidTransform(p_WB)
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base_link, instance), X_WB)
        if add_scene is not None:
            add_scene(plant, X_WB)
        instances.append(instance)
    plant.Finalize()
    meshcat = get_meshcat()
    if camera is not None:
        eye: Any = np.asarray(camera[0], dtype=float)  # Any: pydrake's stubs match no numpy array
        target: Any = np.asarray(camera[1], dtype=float)
        meshcat.SetCameraPose(eye, target)
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)

    t_end = max(float(np.asarray(t)[-1]) for t, _ in trajectories.values())
    times = np.arange(0.0, t_end + 0.5 / frame_rate, 1.0 / frame_rate)
    for k, (label, (t, q)) in enumerate(trajectories.items()):
        t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[0] != t.shape[0] or q.shape[1] != plant.num_positions(instances[k]):
            raise InputError(
                f"trajectories[{label!r}]: expected t (N,) and q (N, {plant.num_positions(instances[k])}), "
                f"got {t.shape} and {q.shape}"
            )
    meshcat.StartRecording(frame_rate, False)
    for time in times:
        context.SetTime(float(time))
        for k, (t, q) in enumerate(trajectories.values()):
            t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
            qk: Any = np.array([np.interp(time, t, q[:, j]) for j in range(q.shape[1])])
            plant.SetPositions(plant_context, instances[k], qk)
        diagram.ForcedPublish(context)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    html = meshcat.StaticHtml()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html)
    _log.info("wrote %s (%d frames, %.1f MB)", path, len(times), len(html) / 1e6)
    return path
