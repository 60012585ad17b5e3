import numpy as np
import pytest

from evalkit.core.types import DrivingCommand, Trajectory, TrajectoryError


def test_trajectory_accepts_eight_poses_and_freezes_them():
    traj = Trajectory(np.zeros((8, 3)))
    assert traj.times_s[-1] == pytest.approx(4.0)
    with pytest.raises(ValueError):
        traj.poses[0, 0] = 1.0


@pytest.mark.parametrize(
    "poses, message",
    [
        (np.zeros((8, 2)), "expected shape"),
        (np.zeros((7, 3)), "expected 8 poses"),
        (np.zeros(24), "expected shape"),
        ([["a", "b", "c"]] * 8, "numeric"),
    ],
)
def test_malformed_trajectories_are_rejected_with_the_reason(poses, message):
    with pytest.raises(TrajectoryError, match=message):
        Trajectory(poses)


def test_nan_pose_names_pose_and_column():
    poses = np.zeros((8, 3))
    poses[5, 2] = np.nan
    with pytest.raises(TrajectoryError, match="pose 5, column h"):
        Trajectory(poses)


def test_command_one_hot_order_is_left_straight_right_unknown():
    assert DrivingCommand.RIGHT.one_hot.tolist() == [0, 0, 1, 0]
    assert DrivingCommand.UNKNOWN.one_hot.tolist() == [0, 0, 0, 1]
