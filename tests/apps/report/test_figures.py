"""Matplotlib figures of the experiments (apps/report/figures.py): files written, and the figures' axes, labels
and data read back from matplotlib's objects.

The functions return the PNG's path; the figure itself is caught on its way to ``savefig``.
Drawn data are the inputs times a unit factor (1e3 for mm, 180/pi for degrees), so they compare to
a few ulps: rtol 1e-12.
"""

from __future__ import annotations

import contextlib
import textwrap

import numpy as np
import pytest
from matplotlib.figure import Figure

from multipoint_ctrl.apps.report.figures import (
    DEG,
    MM,
    MOTION_FRACTION,
    plot_clearance,
    plot_held_load,
    plot_response,
    plot_sweep,
    snapshot_indices,
)

RTOL = 1e-12


@contextlib.contextmanager
def _recording_savefig():
    figures: list[Figure] = []
    savefig = Figure.savefig

    def recording(self, *args, **kwargs):
        figures.append(self)
        return savefig(self, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", recording)
        yield figures


@pytest.fixture
def saved():
    """The figures saved during the test, in order (each is still whole after ``plt.close``)."""
    with _recording_savefig() as figures:
        yield figures


def _is_png(path) -> bool:
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _line(ax, label: str):
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return line


# ---------------------------------------------------------------------------------- plot_response
def _run(scale: float, n: int = 11) -> dict:
    t = np.linspace(0.0, 1.0, n)
    s = np.sin(np.pi * t)
    chain = np.stack([np.column_stack((0.2 * np.arange(7), scale * s[i] * np.arange(7) / 60)) for i in range(n)])
    return {
        "t": t,
        "chain_xy": chain,  # (n, 7, 2) [m]
        "displacements": {
            "end": np.column_stack((0.01 * scale * s, -0.02 * scale * s, 0.05 * scale * s)),
            "v1": np.column_stack((0.002 * scale * s, 0.004 * scale * s, 0.01 * scale * s)),
        },
        "row_names": {"end": ("x", "y", "rz"), "v1": ("x", "y", "rz")},
        "virtual_xy": chain[:, 3],
    }


@pytest.fixture(scope="module")
def response(tmp_path_factory):
    """``(path, figure, runs, obstacle)`` of one Fig. 4/5 analogue of two synthetic runs (drawn once: ~1 s)."""
    runs = {"multi-point": _run(1.0), "active stiffness": _run(3.0)}
    box = np.array([[0.2, 0.1], [0.3, 0.1], [0.3, 0.2], [0.2, 0.2]])
    out = tmp_path_factory.mktemp("response")
    with _recording_savefig() as saved:
        path = plot_response(out / "sub" / "fig.png", runs, obstacles=[box], title="Multi-point control wins")
    (fig,) = saved
    return out, path, fig, runs, box


def test_the_response_figure_is_written_with_one_column_per_controller(response):
    out, path, fig, _, _ = response
    assert path == out / "sub" / "fig.png" and _is_png(path)  # its folder made
    axes = np.array(fig.axes).reshape(4, 2)
    assert [ax.get_title() for ax in axes[:, 0]] == [
        "(a) multi-point",
        "(c) end-point translation, multi-point",
        "(e) virtual end-point translation, multi-point",
        "(g) rotation, multi-point",
    ]
    assert axes[0, 1].get_title() == "(b) active stiffness"
    assert (axes[0, 0].get_xlabel(), axes[0, 0].get_ylabel()) == ("x [mm]", "y [mm]")
    assert [ax.get_ylabel() for ax in axes[1:, 1]] == [
        "end-point translation [mm]",
        "virtual end-point translation [mm]",
        "rotation [deg]",
    ]
    assert all(ax.get_xlabel() == "t [s]" for ax in axes[1:].ravel())
    assert fig.get_suptitle() == "Multi-point control wins"


def test_the_response_draws_translations_in_mm_and_rotations_in_degrees(response):
    _, _, fig, runs, _ = response
    axes = np.array(fig.axes).reshape(4, 2)
    for c, run in enumerate(runs.values()):
        end, v1 = run["displacements"]["end"], run["displacements"]["v1"]
        # rows the points do not have (z) are left out
        assert [ln.get_label() for ln in axes[1, c].get_lines()[:2]] == ["end-point x", "end-point y"]
        np.testing.assert_allclose(_line(axes[1, c], "end-point x").get_ydata(), end[:, 0] * 1e3, rtol=RTOL)
        np.testing.assert_allclose(_line(axes[1, c], "end-point y").get_ydata(), end[:, 1] * 1e3, rtol=RTOL)
        np.testing.assert_allclose(_line(axes[2, c], "virtual y").get_ydata(), v1[:, 1] * 1e3, rtol=RTOL)
        np.testing.assert_allclose(_line(axes[3, c], "end-point φ").get_ydata(), end[:, 2] * 180 / np.pi, rtol=RTOL)
        np.testing.assert_allclose(_line(axes[3, c], "virtual φ").get_ydata(), v1[:, 2] * 180 / np.pi, rtol=RTOL)
        np.testing.assert_allclose(_line(axes[3, c], "virtual φ").get_xdata(), run["t"], rtol=RTOL)
    assert (MM, DEG) == (1e3, pytest.approx(180 / np.pi, rel=1e-15))


def test_the_response_shares_each_rows_axes_across_the_columns(response):
    _, _, fig, _, _ = response
    axes = np.array(fig.axes).reshape(4, 2)
    for left, right in axes:
        assert left.get_xlim() == right.get_xlim() and left.get_ylim() == right.get_ylim()
    # the larger run (active stiffness, 3x) sets the range of the end-point row
    assert axes[1, 0].get_ylim()[0] <= -0.02 * 3 * 1e3


def test_the_response_stick_figures_obstacles_and_virtual_path(response):
    _, _, fig, runs, box = response
    ax = fig.axes[0]
    run = runs["multi-point"]
    (patch,) = ax.patches
    np.testing.assert_allclose(patch.get_xy()[:4], box * 1e3, rtol=RTOL)  # the obstacle, in mm
    sticks = [ln for ln in ax.get_lines() if ln.get_marker() == "o"]
    # 11 samples of a motion that peaks at t = 0.5 s: rest, peak and end, and 5 snapshots between
    moments = snapshot_indices(run["t"], np.abs(np.sin(np.pi * run["t"])), n=8)
    assert len(sticks) == len(moments) == 8
    for stick, (i, _) in zip(sticks, moments, strict=True):
        np.testing.assert_allclose(stick.get_xydata(), run["chain_xy"][i] * 1e3, rtol=RTOL)
    assert [s.get_label() for s in sticks if not s.get_label().startswith("_")] == [
        "t = 0.00 s: rest",
        "t = 0.50 s: peak",
        "t = 1.00 s: end",
    ]
    assert [round(ln.get_xdata()[0], 12) for ln in fig.axes[2].get_lines() if ln.get_linestyle() == ":"] == [0.5]
    path = _line(ax, "virtual end-point path")
    np.testing.assert_allclose(path.get_xydata(), run["virtual_xy"] * 1e3, rtol=RTOL)


def test_the_snapshots_hold_the_peak_and_the_first_contact_of_a_long_run():
    """A 12 s run that moves in its first 3 s, touches an obstacle at 1 s and peaks at 1.2 s (the pulse runs of
    active stiffness): evenly spread snapshots (every 12/7 s) would miss both moments."""
    t = np.linspace(0.0, 12.0, 2401)  # 5 ms samples
    moved = 0.05 * np.exp(-(((t - 1.2) / 0.5) ** 2))
    t_c = t[::2]
    d_c = 0.03 - 0.75 * moved[::2]  # below 0 from about 0.96 s to 1.44 s
    first = t_c[np.argmax(d_c < 0)]
    assert 0.9 < first < 1.1 and not any(abs(t[i] - first) < 0.05 for i in np.linspace(0, 2400, 8).astype(int))
    moments = snapshot_indices(t, moved, (t_c, d_c), n=8)
    named = {m: t[i] for i, m in moments if m}
    assert named == {"rest": 0.0, "first contact": pytest.approx(first, abs=1e-12), "peak": 1.2, "end": 12.0}
    assert len(moments) == 8 and [i for i, _ in moments] == sorted({i for i, _ in moments})
    window = t[np.flatnonzero(moved > MOTION_FRACTION * moved.max())[-1]]
    between = [t[i] for i, m in moments if not m]
    assert len(between) == 4 and all(0.0 < x < window for x in between)  # in the motion, not the settled tail


def test_the_snapshots_of_a_run_without_contact_or_motion():
    t = np.linspace(0.0, 1.0, 5)
    assert snapshot_indices(t, np.zeros(5), (t, np.full(5, 0.01)), n=3) == [(0, "rest"), (2, ""), (4, "end")]
    # a peak at the first contact keeps the contact's name; never more snapshots than samples
    moments = snapshot_indices(t, np.array([0, 1, 3, 1, 0.0]), (t, np.array([1, 1, -1, 1, 1.0])), n=20)
    assert dict(moments)[2] == "first contact" and len(moments) <= 5


# ---------------------------------------------------------------------------------- plot_sweep
def _sweep_rows(clearance: bool = True) -> list[dict]:
    rows = []
    for profile, sign in (("pulse", 1.0), ("step", -1.0)):
        for b in (2.0, 0.5, 1.0):  # out of order: the lines are drawn in damping order
            for ctrl, null, peak, clear in (("multi-point", None, 0.01, 0.02), ("active stiffness", 0.1, 0.05, -0.01)):
                r = {"profile": profile, "controller": ctrl, "damping": b, "null_compliance": null,
                     "peak_virtual_y": sign * peak / b}  # fmt: skip
                if clearance:
                    r["min_clearance"] = clear * b
                rows.append(r)
    return rows


def test_the_sweep_figure_draws_peaks_and_clearances_against_damping(saved, tmp_path):
    path = plot_sweep(
        tmp_path / "s.png", _sweep_rows(), title="Multi-point stays", clearance_at_rest=0.035, floor=-0.065
    )
    assert _is_png(path)
    (fig,) = saved
    axes = np.array(fig.axes).reshape(2, 2)
    assert [ax.get_title() for ax in axes.ravel()] == [
        "(a) peak |y_v1|, pulse",
        "(b) peak |y_v1|, step",
        "(c) minimum link-obstacle clearance, pulse",
        "(d) minimum link-obstacle clearance, step",
    ]
    assert axes[0, 0].get_ylabel() == "peak |y_v1| towards the obstacles [mm]"
    assert axes[1, 1].get_ylabel() == "minimum clearance [mm] (< 0: collision)"
    assert [ax.get_xlabel() for ax in axes[1]] == ["damping B_j = b I, b [N m s/rad]"] * 2
    b = np.array([0.5, 1.0, 2.0])
    for c in range(2):  # |peak| in mm, whatever its sign (the step's are negative here)
        curves = sorted(ln.get_ydata().tolist() for ln in axes[0, c].get_lines())
        assert curves == [pytest.approx(10 / b, rel=RTOL), pytest.approx(50 / b, rel=RTOL)]
        assert all(ln.get_xdata().tolist() == b.tolist() for ln in axes[0, c].get_lines())
        assert axes[0, c].get_ylim()[0] == 0.0
        levels = sorted(np.asarray(ln.get_ydata(), dtype=float).tolist() for ln in axes[1, c].get_lines())
        assert levels == [[-65.0, -65.0], pytest.approx(-10 * b, rel=RTOL), [0.0, 0.0], pytest.approx(20 * b, rel=RTOL),
                          pytest.approx([35.0, 35.0], rel=RTOL)]  # fmt: skip
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [
        "active stiffness (null 0.1 rad/(N m))",
        "multi-point",
        "contact (clearance 0)",
        "clearance at rest (35 mm)",
        "floor -65 mm: a link fully inside an obstacle",
    ]
    assert fig.get_suptitle() == "Multi-point stays"


def test_the_sweep_figure_without_clearances_has_one_row(saved, tmp_path):
    assert _is_png(plot_sweep(tmp_path / "s.png", _sweep_rows(clearance=False)))
    (fig,) = saved
    assert len(fig.axes) == 2
    assert [ax.get_xlabel() for ax in fig.axes] == ["damping B_j = b I, b [N m s/rad]"] * 2
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [
        "active stiffness (null 0.1 rad/(N m))",
        "multi-point",
    ]
    assert fig.get_suptitle() == ""


# ---------------------------------------------------------------------------------- plot_clearance
def test_the_clearance_figure_draws_each_controller_in_mm_with_its_minimum(saved, tmp_path):
    t = np.linspace(0.0, 2.0, 21)
    series = {"multi-point": (t, 0.035 - 0.01 * np.sin(t)), "active stiffness": (t, 0.035 - 0.05 * np.sin(t))}
    title = "Only active stiffness control reaches the obstacles under the pulse; multi-point control keeps 25 mm"
    path = plot_clearance(tmp_path / "c.png", series, title=title)
    assert _is_png(path)
    (fig,) = saved
    (ax,) = fig.axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("t [s]", "minimum clearance [mm] (< 0: collision)")
    assert ax.get_title() == textwrap.fill(title, 70) and "\n" in ax.get_title()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    m_mp, m_as = (1e3 * float(np.min(d)) for _, d in series.values())
    assert labels == [
        f"multi-point (min {m_mp:.1f} mm)",
        f"active stiffness (min {m_as:.1f} mm)",
        "contact (clearance 0)",
    ]
    assert labels[:2] == ["multi-point (min 25.0 mm)", "active stiffness (min -15.0 mm)"]  # sin(1.6) = 0.99957
    np.testing.assert_allclose(_line(ax, labels[1]).get_ydata(), series["active stiffness"][1] * 1e3, rtol=RTOL)


# ---------------------------------------------------------------------------------- plot_held_load
def _held(closed_loop, fold):
    return {
        "c_star_y": 0.01,
        "paper_law": {"load_N": [0.0, 2.0, 4.0], "compliance_y": [0.01, 0.02, 0.2], "cross_motion": [0.0, 0.1, 0.5]},
        "corrected_at_q_c": {"fold_N": fold},
        "load_aware": {
            "load_N": [0.5, 2.0, 4.0],
            "compliance_y": [0.01, 0.01, 0.0099],
            "cross_motion": [1e-14, 1e-14, 0.05],
            "clipped": [False, False, True],
        },
        "closed_loop": closed_loop,
    }


def test_plot_held_load_draws_the_statics_the_runs_and_the_fold(tmp_path, saved):
    runs = [
        {
            "load_N": 2.0,
            "corrected": False,
            "tangent_compliance_y_m_per_N": 0.021,
            "cross_motion_ratio": 0.1,
            "settled": False,
        },
        {
            "load_N": 2.0,
            "corrected": True,
            "tangent_compliance_y_m_per_N": 0.0101,
            "cross_motion_ratio": 0.01,
            "settled": True,
        },
    ]
    assert _is_png(plot_held_load(tmp_path / "h.png", _held(runs, 3.0), title="the point"))
    a, b = saved[-1].axes
    np.testing.assert_allclose(_line(a, "paper's law, statics").get_ydata(), [0.01, 0.02, 0.2], rtol=RTOL)
    np.testing.assert_allclose(_line(b, 'load="port", statics').get_ydata(), [1e-4, 1e-4, 0.05], rtol=RTOL)
    np.testing.assert_allclose(_line(a, "paper's law, Drake").get_ydata(), [0.021], rtol=RTOL)
    np.testing.assert_allclose(_line(a, "not settled in 150 s").get_xdata(), [2.0], rtol=RTOL)
    np.testing.assert_allclose(_line(a, "correction at q_c: fold, 3.00 N").get_xdata(), [3.0, 3.0], rtol=RTOL)
    assert a.get_yscale() == "log" and "[m/N]" in a.get_ylabel()


def test_plot_held_load_without_runs_or_fold(tmp_path, saved):
    assert _is_png(plot_held_load(tmp_path / "h.png", _held(None, None)))
    a, _ = saved[-1].axes
    labels = {ln.get_label() for ln in a.get_lines()}
    assert {"paper's law, statics", 'load="port", statics'} <= labels
    assert not any("Drake" in x or "fold" in x or "settled" in x for x in labels)
