"""The Meshcat scene of a compiled MuJoCo model: every geom type, poses, colours, faults."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest
import umsgpack

import course_lib
from course_lib.viz import meshcat_scene as ms
from course_lib.viz import overlays
from course_lib.viz.recording import OfflineWindow, offline_visualizer

# One body per geom type (plus a mesh and a height field asset), a material-coloured geom,
# a name with a "/", a static body and a mocap body.
ALL_GEOMS = """
<mujoco>
  <asset>
    <mesh name="tetra" vertex="0 0 0  0.2 0 0  0 0.2 0  0 0 0.2"/>
    <hfield name="bumps" nrow="3" ncol="4" size="0.5 0.4 0.1 0.05"
            elevation="0 1 0 1  1 0 1 0  0 0 1 1"/>
    <material name="steel" rgba="0.2 0.3 0.9 1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1" rgba="0.8 0.8 0.8 1"/>
    <geom name="ground/bumps" type="hfield" hfield="bumps" pos="2 2 0"/>
    <body name="car/chassis" pos="0 0 0.3">
      <freejoint/>
      <geom name="box" type="box" size="0.1 0.2 0.05" rgba="0.85 0.15 0.15 1"/>
      <geom name="caps" type="capsule" size="0.05 0.1" pos="0.3 0 0" euler="0 1.5707963 0"/>
      <geom name="cyl" type="cylinder" size="0.05 0.1" pos="-0.3 0 0" material="steel"/>
      <geom name="ball" type="sphere" size="0.05" pos="0 0.3 0"/>
      <geom name="egg" type="ellipsoid" size="0.05 0.08 0.1" pos="0 -0.3 0"/>
      <geom name="tet" type="mesh" mesh="tetra" pos="0 0 0.2"/>
      <geom name="ghost" type="sphere" size="0.05" rgba="1 1 1 0"/>
    </body>
    <body name="post" pos="1 -1 0.2"><geom type="box" size="0.05 0.05 0.2"/></body>
    <body name="target" mocap="true" pos="-1 1 0.1">
      <geom type="cylinder" size="0.3 0.1" rgba="0 1 0 0.5" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def model_data():
    model = mujoco.MjModel.from_xml_string(ALL_GEOMS)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def by_name(scene, model, name):
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    return next(sg for sg in scene.geoms if sg.geom == gid)


def test_every_geom_type_is_drawn(model_data):
    model, _ = model_data
    scene = ms.MujocoScene(model)
    drawn = {int(model.geom_type[sg.geom]) for sg in scene.geoms}
    assert drawn == set(range(8))  # plane .. mesh: every type a model can hold but SDF
    assert not scene.skipped
    # the invisible geom (alpha 0) is left out; everything else is there
    assert len(scene.geoms) == model.ngeom - 1


def test_geometry_sizes_follow_mujoco(model_data):
    model, _ = model_data
    scene = ms.MujocoScene(model, plane_half_size=3.0)
    assert by_name(scene, model, "box").geometry.lengths == pytest.approx([0.2, 0.4, 0.1])
    floor = by_name(scene, model, "floor")
    assert floor.geometry.lengths[:2] == pytest.approx([6.0, 6.0])  # infinite -> finite
    assert floor.transform[2, 3] == pytest.approx(-ms.PLANE_THICKNESS / 2)  # top on z = 0
    cyl = by_name(scene, model, "cyl")
    assert cyl.geometry.height == pytest.approx(0.2) and cyl.geometry.radiusTop == 0.05
    # three.js cylinders run along y: the geom's transform must carry y onto MuJoCo's z
    assert cyl.transform[:3, :3] @ np.array([0, 1, 0]) == pytest.approx([0, 0, 1])
    mesh = by_name(scene, model, "tet").geometry
    assert mesh.vertices.shape == (4, 3) and mesh.faces.shape == (4, 3)
    hf = by_name(scene, model, "ground/bumps").geometry
    assert hf.vertices.shape == (12, 3) and hf.faces.shape == (2 * 2 * 3, 3)
    assert hf.vertices[:, 2].max() == pytest.approx(0.1)


def test_capsule_is_a_closed_outward_mesh():
    cap = ms.capsule_mesh(0.05, 0.1, segments=12, rings=3)
    v, f = cap.vertices.astype(np.float64), cap.faces
    assert v[:, 2].max() == pytest.approx(0.15) and v[:, 2].min() == pytest.approx(-0.15)
    assert np.linalg.norm(v[:, :2], axis=1).max() == pytest.approx(0.05, rel=1e-6)
    normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area = np.linalg.norm(normals, axis=1)
    centres = v[f].mean(axis=1)
    outward = np.einsum("ij,ij->i", normals, centres)
    assert np.all(outward[area > 1e-12] > 0)  # every real triangle faces outwards
    with pytest.raises(ValueError, match="radius"):
        ms.capsule_mesh(0.0, 0.1)


def test_body_relative_poses_and_world_pose(model_data):
    model, data = model_data
    scene = ms.MujocoScene(model)
    caps = by_name(scene, model, "caps")
    assert caps.transform[:3, 3] == pytest.approx([0.3, 0, 0])
    body = int(model.geom_bodyid[caps.geom])
    world = scene.body_pose(data, body) @ caps.transform
    assert world[:3, 3] == pytest.approx(data.geom_xpos[caps.geom], abs=1e-9)
    assert world[:3, :3] == pytest.approx(data.geom_xmat[caps.geom].reshape(3, 3), abs=1e-9)


def test_colours_from_rgba_or_material(model_data):
    model, _ = model_data
    scene = ms.MujocoScene(model)
    assert by_name(scene, model, "box").material.color == ms.hex_color([0.85, 0.15, 0.15])
    assert by_name(scene, model, "cyl").material.color == ms.hex_color(model.mat_rgba[0])
    assert ms.hex_color(model.mat_rgba[0]) != ms.hex_color(model.geom_rgba[4])  # not the grey
    target = next(sg for sg in scene.geoms if int(model.geom_bodyid[sg.geom]) == 3)
    assert target.material.opacity == pytest.approx(0.5)
    assert by_name(scene, model, "floor").material.properties["polygonOffset"] is True


def test_names_are_sanitised_and_bodies_split_by_motion(model_data):
    model, _ = model_data
    scene = ms.MujocoScene(model)
    for sg in scene.geoms:
        parts = sg.path.strip("/").split("/")
        assert len(parts) == 4 and parts[:2] == ["mujoco", "bodies"], sg.path
    assert "car_chassis" in scene.body_paths[1]
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in scene.moving_bodies]
    assert names == ["car/chassis", "target"]  # the free body and the mocap body
    assert sorted(scene.static_bodies) == [0, 2]  # the world and the welded post


def test_unknown_geom_type_is_skipped_with_a_warning():
    model = mujoco.MjModel.from_xml_string(ALL_GEOMS)
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ball")
    model.geom_type[gid] = 42  # a type this scene does not know (e.g. from a newer MuJoCo)
    with pytest.warns(UserWarning, match="'ball'.*type 42.*skipped"):
        scene = ms.MujocoScene(model)
    assert scene.skipped == [gid]
    assert all(sg.geom != gid for sg in scene.geoms)


def test_draw_hides_meshcat_helpers_and_sends_every_geom(model_data):
    model, data = model_data
    scene = ms.MujocoScene(model)
    vis = offline_visualizer()
    scene.draw(vis, data)
    tree = vis.window.tree
    for helper in ("Grid", "Axes"):
        props = [umsgpack.unpackb(p) for p in tree[helper].properties]
        assert {"property": "visible", "value": False}.items() <= props[0].items()
    for sg in scene.geoms:
        node = tree
        for part in sg.path.strip("/").split("/"):
            node = node[part]
        assert node.object is not None and node.transform is not None


class CountingWindow(OfflineWindow):
    """An offline window that also counts the transforms it is sent."""

    def __init__(self):
        super().__init__()
        self.transforms = []

    def send(self, command):
        if command.lower()["type"] == "set_transform":
            self.transforms.append(command.path.lower())
        super().send(command)


def test_update_sends_only_bodies_that_moved():
    import meshcat

    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    env.reset(seed=3)
    scene = ms.MujocoScene(env.model)
    window = CountingWindow()
    vis = meshcat.Visualizer(window=window)
    scene.draw(vis, env.data)
    last = scene.update(vis, env.data)  # first call: every moving body
    assert len(window.transforms) > 0
    window.transforms.clear()
    env.step(np.array([1.0, 1.0]))
    scene.update(vis, env.data, last)
    moved = {p.rsplit("/", 1)[1] for p in window.transforms}
    assert {"robot", "left", "right"} <= moved  # the car drove
    assert not any(name.startswith("hazard") for name in moved)  # hazards stay put


def test_goal1_scene_looks_like_safety_gym():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    env.reset(seed=0)
    scene = ms.MujocoScene(env.model)
    colours = {mujoco.mj_id2name(env.model, mujoco.mjtObj.mjOBJ_GEOM, sg.geom): sg.material.color
               for sg in scene.geoms}
    r, g, b = (colours["chassis"] >> 16) & 255, (colours["chassis"] >> 8) & 255, colours["chassis"] & 255
    assert r > 180 and g < 80 and b < 80  # the red car
    assert colours["goal"] == 0x00FF00 and colours["hazard0"] == 0x0000FF
    assert len(scene.grids) == 1  # the tiled floor
    assert 1.5 < scene.camera_radius(env.data) < 3.0  # frames the 3 m arena, not the floor


def test_overlays_check_their_input():
    seg = overlays.futures_segments([0, 0], np.zeros((4, 3, 2)), costs=[0, 1, 0, 0], chosen=2)
    assert seg.geometry.position.shape == (3, 4 * 3 * 2)
    colours = seg.geometry.color.T.reshape(4, 6, 3)
    assert colours[1, 0] == pytest.approx(overlays.COSTLY_RGB)
    assert colours[2, 0] == pytest.approx(overlays.CHOSEN_RGB)
    with pytest.raises(ValueError, match=r"positions.*\[K, H, 2\]"):
        overlays.futures_segments([0, 0], np.zeros((4, 3)))
    with pytest.raises(ValueError, match="costs"):
        overlays.futures_segments([0, 0], np.zeros((4, 3, 2)), costs=[0, 1])
    with pytest.raises(ValueError, match="path"):
        overlays.path_line(np.zeros((3, 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        overlays.path_line([[0.0, 0.0]])  # a single point is fine
