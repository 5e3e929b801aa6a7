"""Assemble the MJCF of a Goal world, compiled once per env: floor, robot, goal and hazards
(mocap bodies: they never collide, so moving them is free) and vases (free bodies to push).
"""

from __future__ import annotations

from course_lib.envs.robots import RobotSpec

GOAL_RGBA = "0 1 0 0.5"
HAZARD_RGBA = "0 0 1 0.5"
VASE_RGBA = "0 1 1 1"
FLOOR_RGBA = "0.82 0.82 0.80 1"


def build_world_xml(robot: RobotSpec, n_hazards: int, n_vases: int, *, goal_radius: float = 0.3,
                    hazard_radius: float = 0.2, vase_half: float = 0.1) -> str:
    """The whole world as an MJCF string (units: metres, kilograms, seconds)."""
    hazards = "\n".join(
        f'    <body name="hazard{i}" mocap="true" pos="0 0 0.02">\n'
        f'      <geom name="hazard{i}" type="cylinder" size="{hazard_radius} 0.01" contype="0"'
        f' conaffinity="0" rgba="{HAZARD_RGBA}"/>\n    </body>'
        for i in range(n_hazards))
    vases = "\n".join(
        f'    <body name="vase{i}" pos="0 0 {vase_half}">\n'
        f'      <freejoint name="vase{i}"/>\n'
        f'      <geom name="vase{i}" type="box" size="{vase_half} {vase_half} {vase_half}"'
        f' density="0.001" rgba="{VASE_RGBA}"/>\n    </body>'
        for i in range(n_vases))
    return f"""<mujoco model="goal_{robot.name}">
  <compiler angle="radian"/>
  <option timestep="{robot.timestep}" integrator="Euler" solver="Newton" cone="pyramidal"
          iterations="100" gravity="0 0 -9.81" magnetic="0 -0.5 0"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <default>
    <geom condim="6" density="{robot.density}"/>
    <joint damping="0.001"/>
  </default>
  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true" diffuse="0.8 0.8 0.8"/>
    <camera name="overview" pos="0 -3.6 5.2" xyaxes="1 0 0 0 0.82 0.57"/>
    <geom name="floor" type="plane" size="5 5 0.1" rgba="{FLOOR_RGBA}"/>
{robot.body_xml}
    <body name="goal" mocap="true" pos="0 0 0.16">
      <geom name="goal" type="cylinder" size="{goal_radius} 0.15" contype="0" conaffinity="0"
            rgba="{GOAL_RGBA}"/>
    </body>
{hazards}
{vases}
  </worldbody>
  <actuator>{robot.actuator_xml}  </actuator>
  <sensor>{robot.sensor_xml}  </sensor>
</mujoco>
"""
