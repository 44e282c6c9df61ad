import numpy as np

from tests.chain.scenes import thesis_camera
from tofnav_cli.chain.average import TemporalAverage


def _yaw_about_camera_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    m = np.eye(4)
    m[:3, :3] = [[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]]
    return m


def _turn_past_wall(f: TemporalAverage, spike: bool = False) -> np.ndarray:
    """A wall at z = 3 in odom; the camera turns 5 deg per frame, so new wall enters at its right edge."""
    cam = thesis_camera(0.2)
    rays = cam.pixel_rays()
    keep = np.zeros((cam.height, cam.width), bool)
    for k in range(4):
        pose = _yaw_about_camera_y(5.0 * k)
        world = rays @ pose[:3, :3].T
        dist = 3.0 / world[..., 2]
        if spike and k == 3:
            dist[cam.height // 2, cam.width // 2] += 0.5  # an outlier where older frames saw the wall
        _, keep = f.apply((rays * dist[..., None]).astype(np.float32), np.ones(dist.shape, bool), pose, cam)
    return keep


def test_points_entering_the_view_pass_with_the_confirmations_they_can_have() -> None:
    f = TemporalAverage(10, 0.05, 3)
    keep = _turn_past_wall(f)
    # the right-most columns were outside every older frame's view: nothing could confirm them
    assert keep[2:-2, -2:].all()
    # the rest was seen by all three older frames and confirmed by them
    assert keep[2:-2, 2:-6].all()


def test_points_older_frames_saw_still_need_their_confirmations() -> None:
    f = TemporalAverage(10, 0.05, 3)
    keep = _turn_past_wall(f, spike=True)
    cam = thesis_camera(0.2)
    assert not keep[cam.height // 2, cam.width // 2]
