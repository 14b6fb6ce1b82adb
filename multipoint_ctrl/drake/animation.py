"""Offline Meshcat animations: recorded joint trajectories of one or more arms as a static HTML page.

Each trajectory gets its own copy of the arm (a model instance, its base placed side by side);
obstacles are drawn for each copy. Drake's ``Meshcat.StaticHtml()`` inlines the viewer, so the
page opens without a network. The page is labelled: each copy carries its trajectory's label (the
controller) in the 3-D view, and a banner shows the run's name and the animation's time.
"""

from __future__ import annotations

import contextlib
import html as html_lib
import json
import logging
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from ..errors import InputError

__all__ = ["write_animation_html", "get_meshcat", "label_page", "HOLD_AT_END"]

_log = logging.getLogger(__name__)
_MESHCAT: Meshcat | None = None


@contextlib.contextmanager
def _quiet_drake_log() -> Iterator[None]:
    """Hold Drake's INFO lines (Meshcat's "listening for connections at ...") back for a while."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        logger.setLevel(level)


def get_meshcat() -> Meshcat:
    """One Meshcat server per process (each ``Meshcat()`` opens a port), cleared for reuse.

    The server's "listening for connections" line is not logged: the pages written here are
    offline, and nobody is meant to connect.
    """
    global _MESHCAT
    if _MESHCAT is None:
        with _quiet_drake_log():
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
    run_name: str = "",
    label_offset: Sequence[float] = (0.0, 0.0, 0.9),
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
        run_name: shown in the banner with the time (e.g. "pulse 0.1 s, B_j = 1 I").
        label_offset: where each copy's label is anchored, from its base [m] (world axes).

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
    anchors = [
        {"text": label, "p": (np.asarray(spacing, dtype=float) * k + np.asarray(label_offset, dtype=float)).tolist()}
        for k, label in enumerate(trajectories)
    ]
    html = label_page(meshcat.StaticHtml(), anchors, run_name)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html)
    _log.info("wrote %s (%d frames, %.1f MB)", path, len(times), len(html) / 1e6)
    return path


_OVERLAY = """
<div id="mpc-banner" style="position:fixed;left:12px;top:10px;z-index:10;font:15px/1.35 sans-serif;
 background:rgba(255,255,255,0.85);padding:6px 10px;border-radius:4px;pointer-events:none">
 <b id="mpc-run">{run}</b><br><span id="mpc-time" data-time="0" data-plays="0" data-ends="0">t = 0.00 s</span></div>
<div id="mpc-labels"></div>
<script>
(function () {{
  const anchors = {anchors};
  const HOLD_MS = {hold_ms};  // the last frame is held this long before the animation plays again
  const GAP = 4;  // [px] between two labels
  const box = document.getElementById("mpc-labels");
  const clock = document.getElementById("mpc-time");
  const tags = anchors.map(function (a) {{
    const d = document.createElement("div");
    d.className = "mpc-label";
    d.textContent = a.text;
    d.style.cssText = "position:fixed;z-index:9;font:bold 14px sans-serif;" +
      "background:rgba(255,255,255,0.85);padding:2px 6px;border-radius:3px;pointer-events:none;white-space:nowrap";
    box.appendChild(d);
    return d;
  }});
  function apply(m, p) {{
    return [m[0] * p[0] + m[4] * p[1] + m[8] * p[2] + m[12], m[1] * p[0] + m[5] * p[1] + m[9] * p[2] + m[13],
            m[2] * p[0] + m[6] * p[1] + m[10] * p[2] + m[14], m[3] * p[0] + m[7] * p[1] + m[11] * p[2] + m[15]];
  }}
  // Each label sits centred above its anchor; where two would overlap, the one further right moves up
  // above the other (labels are placed left to right, each clear of every one placed before it).
  function place(items) {{
    items.sort(function (a, b) {{ return a.x - b.x; }});
    const placed = [];
    items.forEach(function (it) {{
      const w = it.tag.offsetWidth, h = it.tag.offsetHeight;
      let left = it.x - w / 2, top = it.y - h;
      for (let moved = true, n = 0; moved && n < 50; n++) {{
        moved = false;
        placed.forEach(function (q) {{
          const across = left < q.left + q.w + GAP && q.left < left + w + GAP;
          if (across && top < q.top + q.h + GAP && q.top < top + h + GAP) {{
            top = q.top - h - GAP;
            moved = true;
          }}
        }});
      }}
      it.tag.style.left = left + "px";
      it.tag.style.top = top + "px";
      placed.push({{left: left, top: top, w: w, h: h}});
    }});
  }}
  // The animation plays when at least half of it is in the reader's view (the page it is embedded in
  // scrolled to it), and again after a pause at its end while it stays in view.
  let inView = false, wasPlaying = false, finishedAt = null, armed = false;
  new IntersectionObserver(function (entries) {{
    entries.forEach(function (e) {{
      const now = e.isIntersecting && e.intersectionRatio >= 0.5;
      if (now && !inView) finishedAt = finishedAt === null ? null : -Infinity;
      inView = now;
    }});
  }}, {{threshold: [0, 0.5, 1]}}).observe(document.documentElement);
  function start(a) {{
    a.reset();
    a.play();
    if (finishedAt !== null) clock.dataset.held = String(performance.now() - finishedAt);  // [ms]
    finishedAt = null;
    clock.dataset.plays = String(Number(clock.dataset.plays) + 1);
  }}
  function drive(a, t) {{
    if (!a.actions.length) return;
    if (!armed) {{  // Meshcat starts it on load: hold it at its start until it is seen
      armed = true;
      a.pause();
      a.reset();
      wasPlaying = false;
    }}
    // At its end Meshcat's animator stops and rewinds its actions (a reader's pause keeps their time);
    // a slow page may render no frame near the end, so the rewind, not the time, says it ended.
    if (!a.playing && wasPlaying && t === 0) {{
      finishedAt = performance.now();
      clock.dataset.ends = String(Number(clock.dataset.ends) + 1);
    }}
    const started = Number(clock.dataset.plays) > 0;
    if (inView && !a.playing && (!started || (finishedAt !== null && performance.now() - finishedAt >= HOLD_MS))) {{
      start(a);
    }}
    wasPlaying = a.playing;
  }}
  function tick() {{
    const v = window.viewer;
    if (v && v.camera && v.renderer) {{
      const r = v.renderer.domElement.getBoundingClientRect();
      v.scene.updateMatrixWorld();
      const items = [];
      anchors.forEach(function (a, k) {{
        const w = apply(v.scene.matrixWorld.elements, a.p);
        const c = apply(v.camera.projectionMatrix.elements, apply(v.camera.matrixWorldInverse.elements, w));
        const show = c[3] > 0;
        tags[k].style.display = show ? "block" : "none";
        if (show) items.push({{tag: tags[k], x: r.left + (c[0] / c[3] + 1) / 2 * r.width,
                               y: r.top + (1 - c[1] / c[3]) / 2 * r.height}});
      }});
      place(items);
      const acts = v.animator ? v.animator.actions : [];
      const t = acts.reduce(function (m, x) {{ return Math.max(m, x.time); }}, 0);
      if (v.animator) drive(v.animator, t);
      const shown = finishedAt !== null ? v.animator.duration : t;  // the last frame stays on screen
      clock.textContent = "t = " + shown.toFixed(2) + " s";
      clock.dataset.time = String(shown);
    }}
    window.requestAnimationFrame(tick);
  }}
  window.requestAnimationFrame(tick);
}})();
</script>
"""

#: how long the last frame of an animation is held before it plays again [s]
HOLD_AT_END = 1.5


def label_page(page: str, anchors: Sequence[Mapping[str, Any]], run_name: str = "") -> str:
    """Add labels to a Meshcat page: a banner with the run's name and the time, and 3-D anchored tags.

    The tags never overlap (where two would, the one further right is lifted above the other). The
    animation waits until at least half of it is in the reader's view (scrolled to, where the page
    is embedded), plays, holds its last frame :data:`HOLD_AT_END` s and plays again while in view.
    The banner's time element carries ``data-time`` (the time shown [s]), ``data-plays`` and
    ``data-ends`` (how many times the animation started and reached its end) and ``data-held`` (how
    long its end was last held before it played again [ms]).

    Args:
        page: the HTML of ``Meshcat.StaticHtml()`` (its viewer is the global ``viewer``).
        anchors: ``[{"text": label, "p": (x, y, z)}]``, each tag's anchor in Drake's world [m].
        run_name: the banner's first line.

    Returns:
        The page with the overlay inserted before ``</body>``.

    Raises:
        InputError: a page without ``</body>``.
    """
    cut = page.rfind("</body>")
    if cut < 0:
        raise InputError("page: expected an HTML page with </body>, got none")
    data = json.dumps([{"text": str(a["text"]), "p": [float(x) for x in a["p"]]} for a in anchors])
    overlay = _OVERLAY.format(
        run=html_lib.escape(run_name), anchors=data.replace("</", "<\\/"), hold_ms=int(HOLD_AT_END * 1000)
    )
    return page[:cut] + overlay + page[cut:]
