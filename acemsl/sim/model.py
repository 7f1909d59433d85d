"""Build the MuJoCo model of a furnished room with N drones and the target box.

Split from ``scene.py`` (which stays pure geometry, testable without MuJoCo).

* Static scene: one invisible collision box per furniture part, wall, floor and ceiling
  (geom group 3), and the visible scene merged into one mesh per colour (group 0, no collision):
  the renderer's cost is per draw call, so ~60 boxes become ~10 meshes.
* Layout pools (``build_model([layout, ...])``, ``SimConfig.layout_pool``): the static scene of
  every layout of the pool, colliders and meshes, in one model; the template shows and collides
  with the first layout only. The others' colliders have ``contype = conaffinity = 0`` and their
  meshes group :data:`HIDDEN_GROUP`, which no camera draws; an environment's copy of the model
  switches to layout ``p`` by rewriting those two fields (``World``), so that one ``MjrContext``
  (uploaded once, from the template) draws every layout. A one-layout model is the same model
  as before pools existed, geom for geom.
* Drones: free bodies (MuJoCo skips contacts between mocap bodies and the world, free bodies
  are collided normally); a collision sphere of ``collision_radius`` (group 3) and a Tello-sized
  visual: body box in the team colour and a dark propeller-guard cross (group 1).
* Target: a free body with one box geom textured with six tag36h11 markers (see ``tags.py``).
  ``target_faces=True`` (the MuJoCo Warp backend, whose ray caster maps a cube texture onto a box
  as one 2-D image) keeps that box as the invisible collider and shows the tags on six thin boxes,
  one per face, each with its marker as a 2-D texture, laid out as MuJoCo's cube map shows them;
  they come after every other geom, so all other geom ids are the same in both models.

We never call ``mj_step``: the dynamics are integrated in numpy (``dynamics.py``), poses are
written into ``qpos``, and MuJoCo provides kinematics, collision detection and rendering.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from acemsl.sim.scene import DRONE_COLOURS, Box, Layout
from acemsl.sim.tags import CUBE_FACES, cube_texture_assets

__all__ = ["SceneIndex", "build_model", "HIDDEN_GROUP", "CATEGORY", "CATEGORY_NAMES", "TARGET_FACE_AXES", "TARGET_FACE_THICKNESS", "target_face_layout"]

CATEGORY_NAMES = ("none", "furniture", "wall", "floor", "ceiling", "drone", "target")
CATEGORY = {n: i for i, n in enumerate(CATEGORY_NAMES)}

DRONE_BODY_HALF = (0.05, 0.045, 0.02)  # Tello EDU: 98 x 92.5 x 41 mm
CAMERA_OFFSET = 0.105  # forward camera just in front of the collision sphere (m)
HIDDEN_GROUP = 5  # geom group no renderer of the package draws: the meshes of the layouts not shown
TARGET_FACE_THICKNESS = 1e-3  # m, of each tag face of ``build_model(target_faces=True)``

# (local axis, sign) of the target's faces in the order of CUBE_FACES, and the dihedral transform
# (quarter turns counter-clockwise, then a left-right mirror) that makes a face's 2-D texture, as
# MuJoCo Warp maps it onto a thin box, look as MuJoCo's cube map shows that face
TARGET_FACE_AXES = ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1))
_FACE_TRANSFORM = {"right": (3, False), "left": (1, False), "up": (2, False), "down": (0, False),
                   "front": (0, False), "back": (2, False)}


def target_face_layout(half: float) -> tuple[np.ndarray, np.ndarray]:
    """Local positions ``[6, 3]`` and half sizes ``[6, 3]`` of the six tag faces of a target cube of
    half edge ``half`` (``build_model(target_faces=True)``): thin boxes whose outer side is the face."""
    t = TARGET_FACE_THICKNESS / 2
    pos, size = np.zeros((6, 3)), np.full((6, 3), half)
    for i, (axis, sign) in enumerate(TARGET_FACE_AXES):
        pos[i, axis] = sign * (half - t)
        size[i, axis] = t
    return pos, size


def _face_texture_assets() -> dict[str, bytes]:
    import cv2

    out, cube = {}, cube_texture_assets()
    for face in CUBE_FACES:
        img = cv2.imdecode(np.frombuffer(cube[f"tag_{face}.png"], np.uint8), cv2.IMREAD_COLOR)
        k, mirror = _FACE_TRANSFORM[face]
        img = np.rot90(img, k)
        if mirror:
            img = img[:, ::-1]
        ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
        assert ok
        out[f"tagface_{face}.png"] = buf.tobytes()
    return out


@dataclass
class SceneIndex:
    """Ids and addresses into the model, so that hot paths index arrays instead of names."""

    n_drones: int
    drone_body: np.ndarray  # [N]
    drone_qpos: np.ndarray  # [N] address of each drone's free-joint qpos (7 values)
    drone_geom: np.ndarray  # [N] collision sphere
    drone_cam: np.ndarray  # [N] forward camera id
    target_body: int
    target_qpos: int
    target_geom: int
    geom_category: np.ndarray  # [ngeom] index into CATEGORY_NAMES
    geom_drone: np.ndarray  # [ngeom] drone index of a drone collision geom, else -1
    geom_label: list[str]
    n_static_collision: int  # colliders of the first layout (geom ids 0 .. n_static_collision - 1)
    n_visual_meshes: int  # meshes of the first layout (the geom ids after its colliders)
    # per layout of a pool (one entry without a pool): its collider geom ids, and the geom ids a
    # camera draws when it is shown (its meshes; its boxes where they are drawn)
    layout_colliders: list = field(default_factory=list)
    layout_shown: list = field(default_factory=list)
    shown_group: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # [ngeom] group when shown, else -1
    target_face_geom: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # [6] or []
    # the static scene's visual geoms by surface (a colour group of one kind: CATEGORY's wall, floor,
    # ceiling or furniture), for recolouring per environment: the geoms, the surface of each, and the
    # kind and base colour of each surface (surfaces are keyed by kind and colour, not geom order)
    surface_geom: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # [M]
    surface_of_geom: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # [M] index into surfaces
    surface_kind: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # [S] CATEGORY code
    surface_rgba: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # [S, 4]
    texture_material: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # [T] build_model(textures=)


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in np.asarray(values).ravel())


def _box_corners(b: Box) -> np.ndarray:
    hx, hy, hz = b.half
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    return (signs * (hx, hy, hz)) @ rot.T + np.asarray(b.center), rot


# corner indices (x,y,z bits as in _box_corners) of each face, counter-clockwise seen from outside
_FACES = (
    ((0, 1, 3, 2), (-1, 0, 0)),
    ((4, 6, 7, 5), (1, 0, 0)),
    ((0, 4, 5, 1), (0, -1, 0)),
    ((2, 3, 7, 6), (0, 1, 0)),
    ((0, 2, 6, 4), (0, 0, -1)),
    ((1, 5, 7, 3), (0, 0, 1)),
)


ATLAS_CELL = 8  # texels per colour swatch of the static-scene atlas


def merged_mesh(boxes: list[Box], uv: list[tuple[float, float]] | None = None):
    """Vertices, normals, faces (and texcoords) of many boxes as one mesh with flat face normals.

    ``uv[i]`` is the texture coordinate given to every vertex of box i (the centre of its colour
    swatch in an atlas), so one draw call shows many flat colours.
    """
    verts, norms, faces, tex = [], [], [], []
    for bi, b in enumerate(boxes):
        corners, rot = _box_corners(b)
        for idx, n in _FACES:
            base = len(verts)
            wn = rot @ np.asarray(n, dtype=np.float64)
            for i in idx:
                verts.append(corners[i])
                norms.append(wn)
                if uv is not None:
                    tex.append(uv[bi])
            faces.append((base, base + 1, base + 2))
            faces.append((base, base + 2, base + 3))
    out = (np.asarray(verts), np.asarray(norms), np.asarray(faces, dtype=np.int64))
    return out + (np.asarray(tex),) if uv is not None else out


def planar_texcoords(boxes: list[Box]) -> np.ndarray:
    """Texture coordinates ``[V, 2]`` in metres for the vertices of ``merged_mesh(boxes)`` (same
    order): each face is mapped along two of its box's axes in the world frame (vertical faces:
    horizontal, then up), so a material's ``texrepeat`` gives repeats per metre on every face."""
    axes = {0: (1, 2), 1: (0, 2), 2: (0, 1)}  # face normal's local axis -> the face's two local axes
    tex = []
    for b in boxes:
        corners, rot = _box_corners(b)
        for idx, n in _FACES:
            a, c = axes[int(np.flatnonzero(n)[0])]
            tex.extend(corners[list(idx)] @ rot[:, [a, c]])
    return np.asarray(tex)


def _kind(label: str) -> str:
    return label if label in ("floor", "ceiling", "wall") else "furniture"


def _png(rgb: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR))
    assert ok
    return buf.tobytes()


def colour_atlas(colours: list[tuple]) -> tuple[bytes, list[tuple[float, float]]]:
    """PNG of a row of flat colour swatches and the texture coordinate of each swatch's centre."""
    import cv2

    c = ATLAS_CELL
    img = np.zeros((c, c * len(colours), 3), dtype=np.uint8)
    for i, rgba in enumerate(colours):
        img[:, i * c:(i + 1) * c] = np.round(np.asarray(rgba[:3]) * 255)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    assert ok
    # MuJoCo's v axis runs from the image bottom; rows are uniform, so v = 0.5 either way
    return buf.tobytes(), [((i + 0.5) / len(colours), 0.5) for i in range(len(colours))]

def build_model(
    layout: Layout | Sequence[Layout],
    n_drones: int,
    *,
    collision_radius: float = 0.1,
    physics_dt: float = 0.02,
    merge_static: str | bool = "colour",
    fovy_deg: float = 55.6,
    target_faces: bool = False,
    draw_boxes: bool = False,
    textures: dict[str, np.ndarray] | None = None,
) -> tuple[mujoco.MjModel, SceneIndex]:
    """The MJCF of the room; ``merge_static``: "colour" (default: one flat-coloured mesh per colour,
    ~11 draw calls), "atlas" (one mesh textured from a colour atlas plus the ceiling: 2 draw
    calls, but texturing costs llvmpipe more than the draw calls it saves: 10 % slower at 64x64,
    40 % at 224x224) or "none" (a geom per box, the plain baseline). ``draw_boxes`` shows the
    collision boxes in their colours and hides the merged meshes (group 3) instead, with the same
    geom ids: a ray caster (MuJoCo Warp) intersects boxes faster than meshes. ``target_faces``: see
    the module docstring. ``layout``: one layout, or a pool of layouts of one room size (see the
    module docstring), the first shown. ``textures`` (name -> RGB uint8 image): 2-D textures compiled
    into the model, each with a material of the same name (``SceneIndex.texture_material``,
    ``texrepeat`` 1 per metre), and texture coordinates in metres on the merged meshes
    (``planar_texcoords``), for per-environment materials (``acemsl.sim.appearance``); none are used
    by any geom."""
    layouts = [layout] if isinstance(layout, Layout) else list(layout)
    if not layouts:
        raise ValueError("build_model: an empty layout pool")
    if len({tuple(lay.size) for lay in layouts}) > 1:
        raise ValueError(f"build_model: the layouts of a pool share one room size, got {sorted({tuple(lay.size) for lay in layouts})}")
    layout = layouts[0]
    if merge_static is True:
        merge_static = "colour"
    if merge_static is False:
        merge_static = "none"
    if merge_static not in ("atlas", "colour", "none"):
        raise ValueError(f"merge_static must be 'atlas', 'colour' or 'none', got {merge_static!r}")
    w, l, h = layout.size
    xml: list[str] = []
    add = xml.append
    add('<mujoco model="acemsl-room">')
    add('<compiler angle="radian" autolimits="true"/>')
    add(f'<option timestep="{physics_dt}" gravity="0 0 0"/>')
    ext = max(w, l, h) / 2
    add(f'<statistic extent="{ext:.3g}" center="0 0 {h / 2:.3g}"/>')
    add(
        "<visual>"
        '<quality shadowsize="0" offsamples="0" numslices="8" numstacks="4" numquads="1"/>'
        '<headlight active="0"/>'
        f'<map znear="{0.01 / ext:.4g}" zfar="{4 * max(w, l) / ext:.4g}"/>'
        '<global offwidth="64" offheight="64"/>'
        "</visual>"
    )
    add("<asset>")
    face_files = {f"file{face}": f"tag_{face}.png" for face in CUBE_FACES}
    add('<texture name="tag" type="cube" ' + " ".join(f'{k}="{v}"' for k, v in face_files.items()) + "/>")
    add('<material name="tag" texture="tag" specular="0" shininess="0" reflectance="0"/>')
    if target_faces:
        for face in CUBE_FACES:
            add(f'<texture name="tagface_{face}" type="2d" file="tagface_{face}.png"/>')
            add(f'<material name="tagface_{face}" texture="tagface_{face}" specular="0" shininess="0" reflectance="0"/>')
    assets = dict(cube_texture_assets())
    if target_faces:
        assets.update(_face_texture_assets())
    for name, img in (textures or {}).items():
        assets[f"{name}.png"] = _png(img)
        add(f'<texture name="{name}" type="2d" file="{name}.png"/>')
        add(f'<material name="{name}" texture="{name}" specular="0" shininess="0" reflectance="0"/>')
    visual: list[tuple[str, str, int, int]] = []  # (mesh name, geom attributes, group when shown, layout)
    surface_keys: list[tuple] = []  # (kind, rgba) of each visual mesh
    for li, lay in enumerate(layouts):
        static = lay.static_boxes()
        pre = f"l{li}_" if li else ""  # the first layout's names are those of a one-layout model
        if merge_static == "colour":
            groups: dict[tuple, list[Box]] = {}
            for b in static:
                groups.setdefault(tuple(round(c, 4) for c in b.rgba), []).append(b)
            for gi, (rgba, boxes) in enumerate(groups.items()):
                v, n, f = merged_mesh(boxes)
                uv = f' texcoord="{_fmt(planar_texcoords(boxes))}"' if textures else ""
                add(f'<mesh name="{pre}static{gi}" vertex="{_fmt(v)}" normal="{_fmt(n)}"{uv} face="{_fmt(f)}" inertia="shell"/>')
                grp = 2 if all(b.label == "ceiling" for b in boxes) else 0  # top views hide group 2
                visual.append((f"{pre}static{gi}", f'rgba="{_fmt(rgba)}"', grp, li))
                kinds = {_kind(b.label) for b in boxes}
                surface_keys.append((kinds.pop() if len(kinds) == 1 else "furniture", rgba))
        elif merge_static == "atlas":
            colours = sorted({tuple(round(c, 4) for c in b.rgba) for b in static})
            png, uvs = colour_atlas(colours)
            assets[f"{pre}atlas.png"] = png
            add(f'<texture name="{pre}atlas" type="2d" file="{pre}atlas.png"/>')
            add(f'<material name="{pre}atlas" texture="{pre}atlas" specular="0" shininess="0" reflectance="0"/>')
            for name, sel, grp in (("static", lambda b: b.label != "ceiling", 0), ("ceiling", lambda b: b.label == "ceiling", 2)):
                boxes = [b for b in static if sel(b)]
                uv = [uvs[colours.index(tuple(round(c, 4) for c in b.rgba))] for b in boxes]
                v, n, f, t = merged_mesh(boxes, uv)
                add(f'<mesh name="{pre}{name}" vertex="{_fmt(v)}" normal="{_fmt(n)}" texcoord="{_fmt(t)}" face="{_fmt(f)}" inertia="shell"/>')
                visual.append((f"{pre}{name}", f'material="{pre}atlas"', grp, li))
    hx, hy, hz = DRONE_BODY_HALF
    arm = 0.095
    drone_parts = [Box((0, 0, 0), (hx, hy, hz), (1, 1, 1, 1))] + [
        Box((0, 0, hz + 0.004), (arm, 0.008, 0.006), (1, 1, 1, 1), a) for a in (math.pi / 4, -math.pi / 4)
    ]
    v, n, f = merged_mesh(drone_parts)
    add(f'<mesh name="drone_vis" vertex="{_fmt(v)}" normal="{_fmt(n)}" face="{_fmt(f)}" inertia="shell"/>')
    add("</asset>")
    add("<worldbody>")
    add('<light name="key" directional="true" pos="0 0 3" dir="0.3 0.2 -1" diffuse="0.7 0.7 0.7" ambient="0.35 0.35 0.35" specular="0 0 0" castshadow="false"/>')
    add('<light name="fill" directional="true" pos="0 0 3" dir="-0.5 -0.4 -0.6" diffuse="0.35 0.35 0.35" specular="0 0 0" castshadow="false"/>')
    labels: list[str] = []
    cats: list[int] = []
    drone_of: list[int] = []

    def geom(s: str, label: str, cat: str, drone: int = -1) -> None:
        add(s)
        labels.append(label)
        cats.append(CATEGORY[cat])
        drone_of.append(drone)

    colliders: list[list[int]] = [[] for _ in layouts]
    shown: list[list[int]] = [[] for _ in layouts]  # what a camera draws of each layout when it is shown
    shown_group: dict[int, int] = {}
    box_keys: list[tuple] = []  # (kind, rgba) of each collision box
    for li, lay in enumerate(layouts):
        for b in lay.static_boxes():
            cat = b.label if b.label in ("floor", "ceiling", "wall") else "furniture"
            grp = HIDDEN_GROUP if li else 2 if b.label == "ceiling" else 0
            vis = f' rgba="{_fmt(b.rgba)}" group="{grp}"'
            hide = ' rgba="0 0 0 0" group="3"' if merge_static != "none" and not draw_boxes else vis
            colliders[li].append(len(labels))
            box_keys.append((_kind(b.label), tuple(round(c, 4) for c in b.rgba)))
            if hide == vis:
                shown[li].append(len(labels))
                shown_group[len(labels)] = 2 if b.label == "ceiling" else 0
            geom(
                f'<geom type="box" size="{_fmt(b.half)}" pos="{_fmt(b.center)}" euler="0 0 {b.yaw:.6g}"{hide}'
                ' contype="1" conaffinity="1"/>',
                b.label,
                cat,
            )
    n_static = len(colliders[0])
    n_meshes = sum(v[3] == 0 for v in visual)
    # the geoms that draw the static scene (of every layout) and the surface (kind, colour) of each
    if merge_static == "colour" and not draw_boxes:
        surf_geom, surf_key = [len(labels) + i for i in range(len(visual))], surface_keys
    elif merge_static == "none" or draw_boxes:
        surf_geom, surf_key = [g for c in colliders for g in c], box_keys
    else:  # the atlas bakes the colours into one texture
        surf_geom, surf_key = [], []
    surfaces = list(dict.fromkeys(surf_key))
    for mesh, attrs, grp, li in visual:
        grp = 3 if draw_boxes else grp
        shown[li].append(len(labels))
        shown_group[len(labels)] = grp
        geom(f'<geom type="mesh" mesh="{mesh}" {attrs} contype="0" conaffinity="0" group="{grp if li == 0 else HIDDEN_GROUP}"/>',
             "static mesh", "none")
    # drones start parked far below the floor; World.reset places them
    for i in range(n_drones):
        rgba = DRONE_COLOURS[i % len(DRONE_COLOURS)]
        add(f'<body name="drone{i}" pos="{10 + i} 0 -50"><freejoint name="drone{i}"/>')
        # camera looks along its -z: forward = body +x, image up = body +z
        add(f'<camera name="drone{i}_cam" pos="{CAMERA_OFFSET} 0 0" xyaxes="0 -1 0 0 0 1" fovy="{fovy_deg:.6g}"/>')
        geom(
            f'<geom name="drone{i}_col" type="sphere" size="{collision_radius}" rgba="0 0 0 0" group="3" '
            'contype="1" conaffinity="1" mass="0.08"/>',
            f"drone{i}",
            "drone",
            i,
        )
        # one draw call per drone: body and propeller-guard cross merged into one mesh
        geom(f'<geom type="mesh" mesh="drone_vis" rgba="{_fmt(rgba)}" contype="0" conaffinity="0" group="1" mass="0"/>', "drone body", "none")
        add("</body>")
    add('<body name="target" pos="0 0 -40"><freejoint name="target"/>')
    look = ' rgba="0 0 0 0" group="3"' if target_faces else ' material="tag" group="0"'
    geom(f'<geom name="target" type="box" size="0.125 0.125 0.125"{look} contype="1" conaffinity="1" mass="0.1"/>', "target", "target")
    if target_faces:
        fpos, fsize = target_face_layout(0.125)
        for face, p, sz in zip(CUBE_FACES, fpos, fsize):
            geom(f'<geom name="target_{face}" type="box" size="{_fmt(sz)}" pos="{_fmt(p)}" material="tagface_{face}" '
                 'contype="0" conaffinity="0" group="0" mass="0"/>', "target face", "target")
    add("</body>")
    add("</worldbody>")
    add("</mujoco>")
    model = mujoco.MjModel.from_xml_string("\n".join(xml), assets=assets)
    # every layout's colliders are compiled as colliding, so that MuJoCo puts them in the world
    # body's collision tree (a geom compiled with contype = conaffinity = 0 never enters it, and
    # switching it on later collides with nothing); the template collides with its first layout only
    for c in colliders[1:]:
        model.geom_contype[c] = 0
        model.geom_conaffinity[c] = 0

    def jadr(name: str) -> int:
        return int(model.jnt_qposadr[model.joint(name).id])

    index = SceneIndex(
        n_drones=n_drones,
        drone_body=np.array([model.body(f"drone{i}").id for i in range(n_drones)], dtype=np.int64),
        drone_qpos=np.array([jadr(f"drone{i}") for i in range(n_drones)], dtype=np.int64),
        drone_geom=np.array([model.geom(f"drone{i}_col").id for i in range(n_drones)], dtype=np.int64),
        drone_cam=np.array([model.camera(f"drone{i}_cam").id for i in range(n_drones)], dtype=np.int64),
        target_body=int(model.body("target").id),
        target_qpos=jadr("target"),
        target_geom=int(model.geom("target").id),
        geom_category=np.asarray(cats, dtype=np.int64),
        geom_drone=np.asarray(drone_of, dtype=np.int64),
        geom_label=labels,
        n_static_collision=n_static,
        n_visual_meshes=n_meshes,
        layout_colliders=[np.asarray(c, dtype=np.int64) for c in colliders],
        layout_shown=[np.asarray(m, dtype=np.int64) for m in shown],
        shown_group=np.array([shown_group.get(g, -1) for g in range(len(labels))], dtype=np.int64),
        target_face_geom=np.array([model.geom(f"target_{f}").id for f in CUBE_FACES] if target_faces else [], dtype=np.int64),
        surface_geom=np.asarray(surf_geom, dtype=np.int64),
        surface_of_geom=np.array([surfaces.index(k) for k in surf_key], dtype=np.int64),
        surface_kind=np.array([CATEGORY[k] for k, _ in surfaces], dtype=np.int64),
        surface_rgba=np.array([rgba for _, rgba in surfaces], dtype=np.float64).reshape(-1, 4),
        texture_material=np.array([model.material(name).id for name in (textures or {})], dtype=np.int64),
    )
    assert model.ngeom == len(labels), (model.ngeom, len(labels))
    return model, index
