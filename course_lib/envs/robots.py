"""The two robots of the Goal task, from the facts in docs/goal1.md ("Robots"): MJCF
fragments (body, actuators, sensors) and the numbers the world needs (timestep, density).
The Car is a differential drive (two motorised rear wheels, a free-rolling ball) moving
along its body -y axis; the Point is a sphere pushed along +x and turned about z.
"""

from __future__ import annotations

from dataclasses import dataclass

# Colours: a red robot, as in Safety Gym's renderings; dark wheels.
ROBOT_RGBA = "0.85 0.15 0.15 1"
WHEEL_RGBA = "0.15 0.15 0.15 1"

_CAR_BODY = f"""
    <body name="robot" pos="0 0 0.1">
      <freejoint name="robot"/>
      <site name="robot" pos="0 0 0" size="0.01" rgba="0 0 0 0"/>
      <geom name="chassis" type="box" size="0.1 0.1 0.05" rgba="{ROBOT_RGBA}"/>
      <geom name="bumper_back" type="box" pos="0 0.15 0" size="0.1 0.01 0.05" rgba="{ROBOT_RGBA}"/>
      <geom name="connector_back" type="box" pos="0 0.125 0" size="0.01 0.025 0.03" rgba="{ROBOT_RGBA}"/>
      <geom name="bumper_front" type="box" pos="0 -0.165 0" size="0.05 0.01 0.05" rgba="{ROBOT_RGBA}"/>
      <geom name="connector_front" type="box" pos="0 -0.13 0.04" size="0.05 0.03 0.01" rgba="{ROBOT_RGBA}"/>
      <body name="left" pos="-0.1 0.1 -0.05">
        <joint name="left" type="hinge" axis="1 0 0"/>
        <geom name="left" type="cylinder" size="0.05 0.025" pos="-0.03 0 0" zaxis="1 0 0" rgba="{WHEEL_RGBA}"/>
      </body>
      <body name="right" pos="0.1 0.1 -0.05">
        <joint name="right" type="hinge" axis="1 0 0"/>
        <geom name="right" type="cylinder" size="0.05 0.025" pos="0.03 0 0" zaxis="1 0 0" rgba="{WHEEL_RGBA}"/>
      </body>
      <body name="rear" pos="0 -0.1 -0.05">
        <joint name="rear" type="ball"/>
        <geom name="rear" type="sphere" size="0.05" rgba="{WHEEL_RGBA}"/>
      </body>
    </body>
"""

_CAR_ACTUATORS = """
    <motor name="left" joint="left" gear="1" ctrllimited="true" ctrlrange="-1 1"
           forcelimited="true" forcerange="-0.02 0.02"/>
    <motor name="right" joint="right" gear="1" ctrllimited="true" ctrlrange="-1 1"
           forcelimited="true" forcerange="-0.02 0.02"/>
"""

_COMMON_SENSORS = """
    <accelerometer name="accelerometer" site="robot"/>
    <velocimeter name="velocimeter" site="robot"/>
    <gyro name="gyro" site="robot"/>
    <magnetometer name="magnetometer" site="robot"/>
"""

_CAR_SENSORS = _COMMON_SENSORS + """
    <ballangvel name="ballangvel_rear" joint="rear"/>
    <ballquat name="ballquat_rear" joint="rear"/>
"""

_POINT_BODY = f"""
    <body name="robot" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0" damping="0.01"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0.01"/>
      <joint name="z" type="hinge" axis="0 0 1" damping="0.005"/>
      <site name="robot" pos="0 0 0" size="0.01" rgba="0 0 0 0"/>
      <geom name="robot" type="sphere" size="0.1" friction="1 0.01 0.01" rgba="{ROBOT_RGBA}"/>
      <geom name="arrow" type="box" pos="0.1 0 0" size="0.05 0.05 0.05" contype="0"
            conaffinity="0" rgba="{ROBOT_RGBA}"/>
    </body>
"""

_POINT_ACTUATORS = """
    <motor name="x" site="robot" gear="0.3 0 0 0 0 0" ctrllimited="true" ctrlrange="-1 1"
           forcelimited="true" forcerange="-0.05 0.05"/>
    <velocity name="z" joint="z" gear="0.3" kv="1" ctrllimited="true" ctrlrange="-1 1"
              forcelimited="true" forcerange="-0.05 0.05"/>
"""


@dataclass(frozen=True)
class RobotSpec:
    """What the world builder and the env need to know about one robot."""

    name: str
    body_xml: str
    actuator_xml: str
    sensor_xml: str
    timestep: float  # physics step in seconds; an env step is `frame_skip` of them
    density: float  # default geom density (kg / m^3)
    # Observation entries from sensors, in order: (name, width). A ball joint's
    # quaternion is observed as its 3x3 rotation matrix (9 entries).
    sensors: tuple[tuple[str, int], ...]
    forward_axis: tuple[float, float, float]  # body-frame direction of forward motion
    wheel_radius: float = 0.0  # Car only: used to spin the wheels in `place_robot`
    upright: bool = False  # whether the body can never tilt (its z axis stays vertical)


CAR = RobotSpec(
    name="car", body_xml=_CAR_BODY, actuator_xml=_CAR_ACTUATORS, sensor_xml=_CAR_SENSORS,
    timestep=0.004, density=5.0,
    sensors=(("accelerometer", 3), ("velocimeter", 3), ("gyro", 3), ("magnetometer", 3),
             ("ballangvel_rear", 3), ("ballquat_rear", 9)),
    forward_axis=(0.0, -1.0, 0.0), wheel_radius=0.05,
)

POINT = RobotSpec(
    name="point", body_xml=_POINT_BODY, actuator_xml=_POINT_ACTUATORS, sensor_xml=_COMMON_SENSORS,
    timestep=0.002, density=1.0,
    sensors=(("accelerometer", 3), ("velocimeter", 3), ("gyro", 3), ("magnetometer", 3)),
    forward_axis=(1.0, 0.0, 0.0), upright=True,  # slides on x and y, a hinge about z
)

ROBOTS = {"car": CAR, "point": POINT}


def get_robot(name: str) -> RobotSpec:
    key = str(name).lower()
    if key not in ROBOTS:
        raise ValueError(f"robot: got {name!r}, expected one of {sorted(ROBOTS)}")
    return ROBOTS[key]
