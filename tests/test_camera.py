import numpy as np
import pytest

from visynth.base.errors import InputError
from visynth.sim.camera import PinholeCamera


def test_project_backproject_round_trip():
    cam = PinholeCamera(300.0, 310.0, 150.5, 99.25, 320, 200)
    depth = np.random.default_rng(0).uniform(0.5, 20, (200, 320))
    pts = cam.backproject(depth)
    uv, z = cam.project(pts)
    u, v = cam.pixel_grid()
    assert np.allclose(uv[..., 0], u) and np.allclose(uv[..., 1], v) and np.allclose(z, depth)


def test_defaults_are_tartanair():
    cam = PinholeCamera.default_for(640, 480)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (320.0, 320.0, 320.0, 240.0)
    assert abs(cam.fovy_deg - np.degrees(2 * np.arctan(240 / 320))) < 1e-12


@pytest.mark.parametrize("kw", [dict(width=0), dict(height=-3), dict(fx=0.0), dict(fy=-1.0), dict(cx=np.nan)])
def test_bad_intrinsics(kw):
    base = dict(fx=100.0, fy=100.0, cx=10.0, cy=10.0, width=20, height=20)
    with pytest.raises(InputError):
        PinholeCamera(**{**base, **kw})


def test_dict_round_trip():
    cam = PinholeCamera(1.5, 2.5, 3.5, 4.5, 6, 7)
    assert PinholeCamera.from_dict(cam.to_dict()) == cam
