"""Surface samples of the links' collision geometry: on the surface (checked with Coal), outward
normals, thinned to the spacing, points inside another shape of the link left out."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from multipoint_ctrl import FrameNotFound, InputError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.link_surface import sample_link_surfaces

PANDA_COLLISION = robots.urdf_path("panda").with_name("panda_collision.urdf")


@pytest.fixture(scope="module")
def panda():
    return robots.load("panda")


@pytest.fixture(scope="module")
def panda_surfaces(panda):
    return sample_link_surfaces(panda, collision_urdf=PANDA_COLLISION, spacing=0.01)


def coal_distance(geometry, X_JG, p_J):
    """Coal's distance [m] from point ``p_J`` (joint frame) to ``geometry`` placed at ``X_JG``: a
    sphere of radius 1e-9 m stands for the point; negative inside."""
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    point = coal.Sphere(1e-9)
    X = coal.Transform3s(X_JG[:3, :3].copy(), X_JG[:3, 3].copy())
    d = coal.distance(geometry, X, point, coal.Transform3s(np.eye(3), np.asarray(p_J, dtype=float)), req, res)
    return d + 1e-9


def test_panda_samples_lie_on_the_links_surface(panda, panda_surfaces):
    s = panda_surfaces
    assert s.links[:7] == tuple(f"panda_link{k}" for k in range(1, 8))
    gm = pin.buildGeomFromUrdf(panda.model, str(PANDA_COLLISION), pin.COLLISION, package_dirs=panda.package_dirs)
    rng = np.random.default_rng(0)
    for li, link in enumerate(s.links):
        geoms = [g for g in gm.geometryObjects if panda.model.frames[g.parentFrame].name == link]
        idx = rng.choice(s.of_link(link), size=40, replace=False)
        for i in idx:
            p = s.points_J[i]
            d = [coal_distance(g.geometry, g.placement.homogeneous, p) for g in geoms]
            # on one shape's surface, inside none: the union's surface (Coal, independently of the sampler)
            assert min(abs(x) for x in d) < 1e-6, (link, d)
            assert min(d) > -1e-6, (link, d)
            # the normal points out: a step along it leaves the union
            out = p + 1e-3 * s.normals_J[i]
            assert min(coal_distance(g.geometry, g.placement.homogeneous, out) for g in geoms) > 0.5e-3
        assert s.link_joint[li] == panda.model.frames[panda.frame_id(link)].parentJoint


def test_samples_are_spaced_as_asked(panda):
    for spacing in (0.01, 0.02):
        s = sample_link_surfaces(panda, collision_urdf=PANDA_COLLISION, links=["panda_link5"], spacing=spacing)
        p = s.points_J
        d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(p))
        nearest = d.min(axis=1)
        assert nearest.min() > 0.0
        # one point per cube of side h: no gap wider than a cube's diagonal and its neighbour's
        assert np.percentile(nearest, 99) < 2 * np.sqrt(3) * spacing
        area = 4 * np.pi * 0.09**2 + 2 * np.pi * 0.09 * 0.15  # about the capsule of link 5's larger part
        assert len(p) > 0.5 * area / spacing**2


def test_meshes_are_sampled_on_their_convex_hull():
    xarm = robots.load("xarm7")
    s = sample_link_surfaces(xarm, links=["link4", "link7"], spacing=0.01)
    assert s.links == ("link4", "link7")
    for li, shapes in enumerate(s.shapes):
        assert [sh.kind for sh in shapes] == ["hull"]
        depth = shapes[0].depth(s.points_J[s.link_of == li])
        assert np.abs(depth).max() < 1e-9  # on the hull's facets
    assert np.allclose(np.linalg.norm(s.normals_J, axis=1), 1.0)


def test_unthinned_samples_are_denser_and_reproducible(panda):
    a = sample_link_surfaces(panda, collision_urdf=PANDA_COLLISION, links=["panda_link7"], thin=False, seed=3)
    b = sample_link_surfaces(panda, collision_urdf=PANDA_COLLISION, links=["panda_link7"], thin=False, seed=3)
    c = sample_link_surfaces(panda, collision_urdf=PANDA_COLLISION, links=["panda_link7"])
    assert np.array_equal(a.points_J, b.points_J)
    assert a.size > 3 * c.size


def test_validation(panda):
    with pytest.raises(FrameNotFound, match=r"links\[0\]"):
        sample_link_surfaces(panda, collision_urdf=PANDA_COLLISION, links=["elbow"])
    with pytest.raises(InputError, match=r"links\[0\]: expected a moving link"):
        sample_link_surfaces(panda, collision_urdf=PANDA_COLLISION, links=["panda_link0"])
    with pytest.raises(InputError, match="spacing"):
        sample_link_surfaces(panda, collision_urdf=PANDA_COLLISION, spacing=0.0)
    with pytest.raises(InputError, match="collision_urdf: expected an existing URDF"):
        sample_link_surfaces(panda, collision_urdf="/nonexistent.urdf")
    with pytest.raises(InputError, match="robot: expected a RobotModel"):
        sample_link_surfaces("panda")  # type: ignore[arg-type]
