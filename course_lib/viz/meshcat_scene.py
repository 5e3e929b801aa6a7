"""A Meshcat scene built from any compiled MuJoCo model (the view of thesis 3.1's task): one
node per body with something to draw, each geom a child at its fixed pose in the body, and
per frame only the moving bodies' transforms (four small messages per step for the Car).
Every geom type is drawn (capsules and height fields as triangle meshes: meshcat 0.3.2's
three.js has no capsule); an unknown type is skipped with a warning. `MujocoScene`
describes the scene without a server; `draw` sends it to any `meshcat.Visualizer`.
"""

from __future__ import annotations

import re
import warnings
from typing import NamedTuple

import numpy as np

from course_lib.envs.mj import mujoco

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated")
    import meshcat.geometry as mg

from course_lib.validation import check_number, check_positive

_DEFAULT_GREY = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)  # MuJoCo's default rgba
PLANE_THICKNESS = 0.02
# A soft light sky, so that red, green and blue stand out. The viewer's colour control
# takes fractions in [0, 1] (it scales them to 0-255 itself).
BACKGROUND_TOP = [0.93, 0.94, 0.96]
BACKGROUND_BOTTOM = [0.72, 0.76, 0.80]


class SceneGeom(NamedTuple):
    """One geom as Meshcat will draw it: its node ``path`` under the scene root, the
    meshcat geometry and material, and its 4x4 ``transform`` relative to its body."""

    body: int
    geom: int
    path: str
    geometry: object
    material: object
    transform: np.ndarray


def sanitize(name: str) -> str:
    """A Meshcat node name: a "/" would open nested nodes, so anything but letters,
    digits, "_", "-" and "." becomes "_"."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", name)


def node_names(model: mujoco.MjModel, kind: str, count: int) -> list[str]:
    """Unique, sanitised node names for the model's bodies or geoms (``kind``)."""
    obj = {"body": mujoco.mjtObj.mjOBJ_BODY, "geom": mujoco.mjtObj.mjOBJ_GEOM}[kind]
    names, seen = [], set()
    for i in range(count):
        name = sanitize(mujoco.mj_id2name(model, obj, i) or "")
        if not name or name in seen:
            name = f"{kind}{i}" if not name else f"{name}_{i}"
        seen.add(name)
        names.append(name)
    return names


def rgba_of(model: mujoco.MjModel, geom: int) -> np.ndarray:
    """The colour MuJoCo's own renderer gives a geom: its material's rgba unless the geom
    sets an rgba of its own (anything other than the default grey)."""
    rgba = np.array(model.geom_rgba[geom], dtype=np.float32)
    matid = int(model.geom_matid[geom])
    if matid >= 0 and np.allclose(rgba, _DEFAULT_GREY):
        rgba = np.array(model.mat_rgba[matid], dtype=np.float32)
    return rgba


def hex_color(rgba) -> int:
    """0xRRGGBB from an rgba in [0, 1]."""
    r, g, b = (int(round(float(np.clip(c, 0.0, 1.0)) * 255)) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def pose_matrix(pos, quat=None, rotation=None) -> np.ndarray:
    """A 4x4 transform from a position and a MuJoCo quaternion (w, x, y, z) or a 3x3."""
    out = np.eye(4)
    if quat is not None:
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=np.float64))
        out[:3, :3] = mat.reshape(3, 3)
    elif rotation is not None:
        out[:3, :3] = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    out[:3, 3] = pos
    return out


def _ring_faces(rows: int, segments: int) -> np.ndarray:
    """Triangles joining consecutive rings of ``segments`` vertices, wound outwards."""
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(segments), indexing="ij")
    a = i * segments + j
    b = i * segments + (j + 1) % segments
    c = a + segments
    d = b + segments
    return np.concatenate([np.stack([a, c, b], -1), np.stack([b, c, d], -1)]).reshape(-1, 3)


def capsule_mesh(radius: float, half_length: float, segments: int = 16,
                 rings: int = 4) -> mg.TriangularMeshGeometry:
    """A capsule along z (MuJoCo's convention): two hemispheres of ``radius`` whose
    centres lie ``half_length`` above and below the origin, joined by a cylinder."""
    check_positive("radius", radius)
    check_number("half_length", half_length, 0)
    # Polar angle from the top pole; the equator appears twice (once per hemisphere).
    phi = np.concatenate([np.linspace(0.0, np.pi / 2, rings + 1),
                          np.linspace(np.pi / 2, np.pi, rings + 1)])
    centre_z = np.repeat([half_length, -half_length], rings + 1)
    theta = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    x = radius * np.sin(phi)[:, None] * np.cos(theta)[None, :]
    y = radius * np.sin(phi)[:, None] * np.sin(theta)[None, :]
    z = (centre_z + radius * np.cos(phi))[:, None] * np.ones_like(theta)[None, :]
    vertices = np.stack([x, y, z], -1).reshape(-1, 3)
    return mg.TriangularMeshGeometry(vertices, _ring_faces(len(phi), segments))


def hfield_mesh(model: mujoco.MjModel, hfield: int) -> mg.TriangularMeshGeometry:
    """The top surface of a height field as triangles (size: x, y, top z, base)."""
    nrow, ncol = int(model.hfield_nrow[hfield]), int(model.hfield_ncol[hfield])
    sx, sy, sz, _ = model.hfield_size[hfield]
    adr = int(model.hfield_adr[hfield])
    height = np.asarray(model.hfield_data[adr:adr + nrow * ncol]).reshape(nrow, ncol) * sz
    gx, gy = np.meshgrid(np.linspace(-sx, sx, ncol), np.linspace(-sy, sy, nrow))
    vertices = np.stack([gx, gy, height], -1).reshape(-1, 3)
    r, c = np.meshgrid(np.arange(nrow - 1), np.arange(ncol - 1), indexing="ij")
    a = (r * ncol + c).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + ncol + 1], -1),
                            np.stack([a, a + ncol + 1, a + ncol], -1)])
    return mg.TriangularMeshGeometry(vertices, faces)


def mesh_geometry(model: mujoco.MjModel, mesh: int) -> mg.TriangularMeshGeometry:
    """A MuJoCo mesh asset as triangles, in the frame the compiler centred it in."""
    vadr, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
    fadr, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
    return mg.TriangularMeshGeometry(model.mesh_vert[vadr:vadr + nv],
                                     model.mesh_face[fadr:fadr + nf])


_X_QUARTER_TURN = pose_matrix(np.zeros(3), rotation=[[1, 0, 0], [0, 0, -1], [0, 1, 0]])


def geom_shape(model: mujoco.MjModel, geom: int, plane_half_size: float = 5.0):
    """(meshcat geometry, extra 4x4 transform inside the geom frame, is_plane) of a geom,
    or None when its type has no Meshcat drawing."""
    kind = int(model.geom_type[geom])
    size = model.geom_size[geom]
    t = mujoco.mjtGeom
    if kind == t.mjGEOM_PLANE:  # size 0 means infinite: draw plane_half_size instead
        hx, hy = (float(s) if s > 0 else plane_half_size for s in size[:2])
        slab = pose_matrix([0.0, 0.0, -PLANE_THICKNESS / 2])  # top face on the plane
        return mg.Box([2 * hx, 2 * hy, PLANE_THICKNESS]), slab, True
    if kind == t.mjGEOM_HFIELD:
        return hfield_mesh(model, int(model.geom_dataid[geom])), np.eye(4), False
    if kind == t.mjGEOM_SPHERE:
        return mg.Sphere(float(size[0])), np.eye(4), False
    if kind == t.mjGEOM_CAPSULE:
        return capsule_mesh(float(size[0]), float(size[1])), np.eye(4), False
    if kind == t.mjGEOM_ELLIPSOID:
        return mg.Ellipsoid([float(s) for s in size[:3]]), np.eye(4), False
    if kind == t.mjGEOM_CYLINDER:  # three.js cylinders run along y, MuJoCo's along z
        return mg.Cylinder(2 * float(size[1]), float(size[0])), _X_QUARTER_TURN, False
    if kind == t.mjGEOM_BOX:
        return mg.Box([2 * float(s) for s in size[:3]]), np.eye(4), False
    if kind == t.mjGEOM_MESH:
        return mesh_geometry(model, int(model.geom_dataid[geom])), np.eye(4), False
    return None


def geom_material(rgba, is_plane: bool = False):
    """A Phong material of the geom's colour; translucent when alpha < 1. Planes get a
    polygon offset so that discs lying on them do not flicker (z-fighting)."""
    extra = {}
    if is_plane:
        extra = {"polygonOffset": True, "polygonOffsetFactor": 1, "polygonOffsetUnits": 4}
    alpha = float(rgba[3])
    if alpha < 1.0:
        extra["depthWrite"] = False  # see-through things do not hide what lies behind
    return mg.MeshPhongMaterial(color=hex_color(rgba), opacity=alpha, reflectivity=0.3,
                                **extra)


def floor_grid(half_x: float, half_y: float, spacing: float, rgba) -> mg.LineSegments:
    """Thin grid lines on a plane (lifted 1 mm), like the tiled floor of Safety Gym."""
    xs = np.arange(-half_x, half_x + 1e-9, spacing)
    ys = np.arange(-half_y, half_y + 1e-9, spacing)
    z = 0.001
    lines = [[[x, -half_y, z], [x, half_y, z]] for x in xs]
    lines += [[[-half_x, y, z], [half_x, y, z]] for y in ys]
    points = np.asarray(lines, dtype=np.float32).reshape(-1, 3).T
    darker = np.clip(np.asarray(rgba[:3]) * 0.82, 0, 1)
    return mg.LineSegments(mg.PointsGeometry(points),
                           mg.LineBasicMaterial(color=hex_color(darker), opacity=0.8))


class MujocoScene:
    """The Meshcat description of a compiled MuJoCo model (nodes, geoms, camera) under the
    node ``root``; ``grid_spacing``: metres between floor grid lines (None: no grid)."""

    def __init__(self, model: mujoco.MjModel, root: str = "mujoco",
                 plane_half_size: float = 5.0, grid_spacing: float | None = 0.5):
        if not isinstance(model, mujoco.MjModel):
            raise ValueError(f"model: got {type(model).__name__}, expected a mujoco.MjModel")
        check_positive("plane_half_size", plane_half_size)
        if grid_spacing is not None:
            check_positive("grid_spacing", grid_spacing)
        self.model = model
        self.root = "/" + sanitize(root)
        body_names = node_names(model, "body", model.nbody)
        geom_names = node_names(model, "geom", model.ngeom)
        self.geoms: list[SceneGeom] = []
        self.grids: list[tuple[str, object, np.ndarray]] = []
        self.skipped: list[int] = []
        for g in range(model.ngeom):
            rgba = rgba_of(model, g)
            if rgba[3] <= 0.0:  # fully transparent: nothing to see
                continue
            shape = geom_shape(model, g, plane_half_size)
            if shape is None:
                self.skipped.append(g)
                warnings.warn(f"geom {g} ({geom_names[g]!r}) has type "
                              f"{int(model.geom_type[g])}, which the Meshcat scene cannot "
                              "draw; it is skipped", UserWarning, stacklevel=2)
                continue
            geometry, inner, is_plane = shape
            body = int(model.geom_bodyid[g])
            path = f"{self.root}/bodies/{body_names[body]}/{geom_names[g]}"
            local = pose_matrix(model.geom_pos[g], model.geom_quat[g])
            self.geoms.append(SceneGeom(body, g, path, geometry,
                                        geom_material(rgba, is_plane), local @ inner))
            if is_plane and grid_spacing is not None:
                hx, hy = (float(length) / 2 for length in geometry.lengths[:2])
                self.grids.append((path + "_grid", floor_grid(hx, hy, grid_spacing, rgba),
                                   local))
        drawn = sorted({sg.body for sg in self.geoms})
        self.body_paths = {b: f"{self.root}/bodies/{body_names[b]}" for b in drawn}
        # Welded to the world (weldid 0) means it never moves; mocap bodies weld to themselves.
        self.moving_bodies = np.array([b for b in drawn if model.body_weldid[b] != 0], dtype=int)
        self.static_bodies = np.array([b for b in drawn if model.body_weldid[b] == 0], dtype=int)

    def body_pose(self, data: mujoco.MjData, body: int) -> np.ndarray:
        """The world pose (4x4) of a body from the simulation state."""
        return pose_matrix(data.xpos[body], rotation=data.xmat[body])

    def camera_radius(self, data: mujoco.MjData) -> float:
        """How far from the origin the scene reaches in the plane, ignoring the floor,
        so a 10 m floor does not push the camera away from a 3 m arena."""
        points = [data.xpos[sg.body] + data.xmat[sg.body].reshape(3, 3) @ sg.transform[:3, 3]
                  for sg in self.geoms if int(self.model.geom_type[sg.geom]) != 0]
        if not points:
            return 1.0
        return max(float(np.max(np.linalg.norm(np.asarray(points)[:, :2], axis=1))), 0.7) + 0.3

    def draw(self, vis, data: mujoco.MjData) -> None:
        """Send the whole scene: hide Meshcat's grid and axes, set a light background and
        a camera looking down at the scene, add every geom, then place every body."""
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Background"].set_property("top_color", BACKGROUND_TOP)
        vis["/Background"].set_property("bottom_color", BACKGROUND_BOTTOM)
        self.set_camera(vis, data)
        for sg in self.geoms:
            node = vis[sg.path]
            node.set_object(sg.geometry, sg.material)
            node.set_transform(sg.transform)
        for path, grid, local in self.grids:
            vis[path].set_object(grid)
            vis[path].set_transform(local)
        for body in self.body_paths:
            vis[self.body_paths[body]].set_transform(self.body_pose(data, body))

    def set_camera(self, vis, data: mujoco.MjData, elevation_deg: float = 60.0,
                   zoom: float = 1.0) -> None:
        """Place the orbit camera on the -y side, looking down at the origin from
        ``elevation_deg``, far enough back to frame the scene. Meshcat 0.3.2's camera always
        orbits the origin, under /Cameras/default/rotated, a y-up frame: (x, y, z) -> (x, z, -y).
        """
        check_positive("zoom", zoom)
        radius = self.camera_radius(data)
        distance = radius / np.tan(np.radians(75.0 / 2)) * 1.25 / zoom  # meshcat's 75 deg
        el = np.radians(elevation_deg)
        y, z = -np.cos(el) * distance, np.sin(el) * distance
        vis["/Cameras/default/rotated/<object>"].set_property("position", [0.0, z, -y])

    def update(self, vis, data: mujoco.MjData, last: dict | None = None,
               tolerance: float = 1e-5) -> dict:
        """Move the moving bodies to their poses in ``data``; with ``last`` (the dict a
        previous call returned) only bodies whose pose changed by more than ``tolerance``
        (metres, or rotation-matrix entries) are sent: a settling vase's micro-motion is not."""
        last = {} if last is None else last
        for body in self.moving_bodies:
            pose = self.body_pose(data, body)
            previous = last.get(body)
            if previous is not None and np.max(np.abs(previous - pose)) < tolerance:
                continue
            vis[self.body_paths[body]].set_transform(pose)
            last[body] = pose
        return last
