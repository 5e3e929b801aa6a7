"""A planner's cost and reward read off the robot's own lidar along the motion the
learned model predicts.

Three steps, one module each:

- `course_lib_study.lidar.decode`: where the lidar shows objects (its peaks, or a cover
  of every place an object may hide) and where a predicted plan takes the robot (dead
  reckoning from the predicted velocimeter and gyro or magnetometer);
- `course_lib_study.lidar.cost`: `LidarCost`, the hazard entries along each plan, with a
  memory of the readings of past decisions;
- `course_lib_study.lidar.reward`: `LidarReward`, the fall in the distance to the goal
  (straight, or the way round the hazards).

`lidar_cost` and `lidar_reward` build them from a run's config and env; the planner takes
them as its ``cost_fn`` and ``reward_fn``.
"""

from course_lib_study.lidar.cost import MODES, LidarCost, lidar_cost
from course_lib_study.lidar.decode import (
    DECODES,
    HEADINGS,
    cover_lidar,
    dead_reckon,
    decode_lidar,
    magnetometer_yaw,
    reckon_with_heading,
)
from course_lib_study.lidar.reward import LidarReward, lidar_reward, route_field

__all__ = ["DECODES", "HEADINGS", "MODES", "LidarCost", "LidarReward", "cover_lidar",
           "dead_reckon", "decode_lidar", "lidar_cost", "lidar_reward", "magnetometer_yaw",
           "reckon_with_heading", "route_field"]
