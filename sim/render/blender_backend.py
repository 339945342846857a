"""Blender back-end (bpy 5): the Scene becomes Blender objects, rendered by Cycles, EEVEE or Workbench.

bpy is optional: this module imports without it, and ``BlenderRenderer`` raises an ``InputError`` naming
the pip command when it is missing. bpy is ONE global Blender instance per process, so only one
``BlenderRenderer`` can be open at a time (opening a second raises ``InputError``; ``close()`` frees it).

Per frame it renders two Blender scenes that share the same objects and camera:

* the *image* scene, with the engine asked for (Cycles by default: samples, denoiser and seed from
  ``RenderSettings``; a GPU when Cycles finds one, else the CPU), which gives the RGB image;
* the *ground-truth* scene: Cycles, 1 sample, a 0.01 px pixel filter and a black emission override, so
  it is a pure ray cast through each pixel centre. Its Z pass is planar metric depth and its object
  index pass the instance id. Cycles writes those data passes from the first sample only, at a
  filter-jittered spot inside the pixel; rendered with the image's 1.5 px filter, an oblique plane's
  depth would be off by centimetres, so ground truth gets its own filter-free render. It also makes
  depth and ids identical whichever engine draws the image.

Both write a multi-layer EXR (float32), read with the OpenEXR package (any number of parts). It is
written interleaved, as one part: Blender 5's default multi-part layout cannot be written with
non-square pixels (fx != fy). The Blender scenes are built once; a sequence only moves the camera
(Cycles keeps its data between frames), so memory does not grow from frame to frame.
EEVEE and Workbench need OpenGL: headless they run on EGL (Mesa llvmpipe without a GPU), where EEVEE
compiles its shaders for minutes on first use (cached afterwards) and takes seconds per tiny frame.

After each ``render``, ``last_seconds`` holds the time of the image and ground-truth passes; ``device``
says where Cycles runs ('CPU' or 'GPU').

Geometry: primitives are tessellated here (spheres 64 x 32, cylinders 64 sides), with UVs in surface
metres / ``period_m`` on every face (imported meshes: each face projected on its most-facing local
plane), so a texture tile spans ``period_m`` metres. Boxes use the box mapping of ``scenes.tessellate``, the
same UVs as the MuJoCo back-end; spheres and cylinders match MuJoCo's ``texuniform`` world scale. Colours and
texture images are linear (scenes.description); the image is sRGB-encoded ("Standard" view transform).
Lights are scaled so a white diffuse surface lit head-on shows ``intensity`` as in MuJoCo (Blender
shows albedo x irradiance / pi): a directional light is a sun of strength ``pi * intensity``; a point
light matches that at the median distance from it to the scene's surfaces, because Blender's lights
fall off with distance and MuJoCo's do not. ``ambient`` lights the world: camera rays
see ``sky_color``, every other ray sees a grey of ``ambient``. Quality 'fast' turns shadows off and
uses 2 light bounces instead of 4.

Camera (docs/design.md §5, with our pixel centres at integer coordinates, Blender's at +0.5): horizontal
sensor fit, ``lens = fx * sensor_width / W``, ``shift_x = ((W-1)/2 - cx) / W``,
``shift_y = (cy - (H-1)/2) * (fx/fy) / W``; fx != fy through the pixel aspect ratio (fy/fx).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenEXR
from PIL import Image

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.scenes.description import Primitive, Scene, TriangleMesh
from visynth.scenes.geometry import object_sdf, scene_extent
from visynth.scenes.lighting import illuminant_rgb
from visynth.scenes.tessellate import box_surface
from visynth.scenes.textures import draw, draw_all, height
from visynth.sim.camera import PinholeCamera
from visynth.sim.frames import cv_to_gl_pose
from visynth.sim.realism import linear_to_srgb_uint8, metered_ev, white_balance_gains
from visynth.sim.render.base import RenderedFrame, RenderSettings

INSTALL_HINT = "pip install bpy==5.0.1 (or pip install 'visynth[blender]'); bpy 5.0.1 needs numpy < 2"
ENGINES = {"cycles": "CYCLES", "eevee": "BLENDER_EEVEE", "workbench": "BLENDER_WORKBENCH"}
SENSOR_WIDTH_MM = 36.0
SPHERE_SEGMENTS, SPHERE_RINGS, CYLINDER_SEGMENTS = 64, 32, 64
MAX_PASS_INDEX = 32767  # Blender's Object.pass_index range
_open_renderer: "BlenderRenderer | None" = None  # bpy is one Blender per process


# ---------------------------------------------------------------- pure geometry (no bpy needed)


@dataclass(frozen=True)
class SurfaceMesh:
    """Triangles in the object's own frame with per-corner UVs in surface metres (divide by the period)."""

    vertices: np.ndarray  # (V, 3) metres
    faces: np.ndarray  # (F, 3) vertex indices
    uv_m: np.ndarray  # (F, 3, 2) metres along the surface
    smooth: np.ndarray  # (F,) bool: smooth-shaded (curved) or flat

    @staticmethod
    def concat(parts: list["SurfaceMesh"]) -> "SurfaceMesh":
        offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
        return SurfaceMesh(
            np.concatenate([p.vertices for p in parts]),
            np.concatenate([p.faces + o for p, o in zip(parts, offsets)]),
            np.concatenate([p.uv_m for p in parts]),
            np.concatenate([p.smooth for p in parts]),
        )


def _grid(points: np.ndarray, uv: np.ndarray, smooth: bool) -> SurfaceMesh:
    """A (n+1, m+1) grid of points -> triangles, welding coincident points (poles, seams) into one vertex
    so smooth shading has no seam, while the UVs stay per corner (continuous across each face)."""
    n, m = points.shape[0] - 1, points.shape[1] - 1
    flat = points.reshape(-1, 3)
    _, first, inverse = np.unique(np.round(flat, 9), axis=0, return_index=True, return_inverse=True)
    # Keep vertex order stable: renumber by first occurrence.
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    vid = rank[inverse.reshape(-1)]
    vertices = flat[first[order]]
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a, b, c, d = (i * (m + 1) + j), ((i + 1) * (m + 1) + j), ((i + 1) * (m + 1) + j + 1), (i * (m + 1) + j + 1)
    corners = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    faces = vid[corners]
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    uvf = uv.reshape(-1, 2)[corners[keep]]
    return SurfaceMesh(vertices, faces[keep], uvf, np.full(int(keep.sum()), smooth))


def _box(half: np.ndarray) -> SurfaceMesh:
    """The box mapping every back-end shares (scenes.tessellate), with UVs in metres (period 1)."""
    v, f, uv = box_surface(half, 1.0)
    return SurfaceMesh(v, f, uv[f], np.zeros(len(f), bool))


def _sphere(r: float) -> SurfaceMesh:
    lon = np.linspace(0.0, 2 * np.pi, SPHERE_SEGMENTS + 1)
    lat = np.linspace(-np.pi / 2, np.pi / 2, SPHERE_RINGS + 1)
    lo, la = np.meshgrid(lon, lat, indexing="ij")  # east before north: outward winding
    pts = r * np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], -1)
    return _grid(pts, np.stack([lo * r, la * r], -1), smooth=True)


def _disc(r: float, z: float, up: bool) -> SurfaceMesh:
    ang = np.linspace(0.0, 2 * np.pi, CYLINDER_SEGMENTS + 1)
    rad = np.array([0.0, r]) if up else np.array([r, 0.0])
    rr, aa = np.meshgrid(rad, ang, indexing="ij")
    pts = np.stack([rr * np.cos(aa), rr * np.sin(aa), np.full_like(rr, z)], -1)
    return _grid(pts, pts[..., :2], smooth=False)


def _cylinder(r: float, h: float) -> SurfaceMesh:
    ang = np.linspace(0.0, 2 * np.pi, CYLINDER_SEGMENTS + 1)
    aa, zz = np.meshgrid(ang, np.array([-h, h]), indexing="ij")
    side = _grid(np.stack([r * np.cos(aa), r * np.sin(aa), zz], -1), np.stack([aa * r, zz], -1), smooth=True)
    # Caps are separate vertices so the side's smooth normals do not bend towards them.
    return SurfaceMesh.concat([side, _disc(r, h, up=True), _disc(r, -h, up=False)])


def _triangle_mesh(mesh: TriangleMesh) -> SurfaceMesh:
    """Imported meshes: each face projected on the local plane most facing it (box mapping), in metres."""
    v, f = mesh.vertices, mesh.faces
    tri = v[f]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    axis = np.argmax(np.abs(normal), axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # the two coordinates across the dominant axis
    uv = np.take_along_axis(tri, np.repeat(keep[:, None, :], 3, axis=1), axis=2)
    return SurfaceMesh(v.copy(), f.copy(), uv, np.zeros(len(f), bool))


def surface_mesh(obj: Primitive | TriangleMesh) -> SurfaceMesh:
    """The triangles Blender draws for one scene object (object frame, metres)."""
    if isinstance(obj, TriangleMesh):
        return _triangle_mesh(obj)
    if obj.shape == "box":
        return _box(np.asarray(obj.size))
    if obj.shape == "sphere":
        return _sphere(obj.size[0])
    if obj.shape == "cylinder":
        return _cylinder(*obj.size)
    raise AssertionError(obj.shape)


@dataclass(frozen=True)
class BlenderCameraParams:
    lens_mm: float
    sensor_width_mm: float
    shift_x: float
    shift_y: float
    pixel_aspect_x: float
    pixel_aspect_y: float


def camera_params(camera: PinholeCamera) -> BlenderCameraParams:
    """K -> Blender camera data (horizontal sensor fit). Our pixel centres are integers, Blender's sit at
    +0.5, so the image centre is (W-1)/2 here. Blender shifts in units of the fitted width W; vertical
    pixels are fx/fy times taller than wide, so a vertical shift of s moves the image by s*W*fy/fx rows."""
    W, H = camera.width, camera.height
    m = min(camera.fx, camera.fy)
    aspect_x, aspect_y = camera.fy / m, camera.fx / m  # pixel height / width = fx / fy
    if max(aspect_x, aspect_y) > 200.0:
        raise InputError(f"camera fx/fy = {camera.fx / camera.fy:.4g}: Blender's pixel aspect ratio stops at 200")
    return BlenderCameraParams(
        lens_mm=camera.fx * SENSOR_WIDTH_MM / W,
        sensor_width_mm=SENSOR_WIDTH_MM,
        shift_x=((W - 1) / 2.0 - camera.cx) / W,
        shift_y=(camera.cy - (H - 1) / 2.0) * (camera.fx / camera.fy) / W,
        pixel_aspect_x=aspect_x,
        pixel_aspect_y=aspect_y,
    )


def point_light_reference_m(scene: Scene, light) -> float:
    """Where a Blender point or area light matches MuJoCo's: its ``falloff_m`` if it has one, else (MuJoCo's
    does not fall off) the median distance from the light to the scene's surfaces, 0.5-20 m."""
    if light.falloff_m > 0:
        return float(light.falloff_m)
    d = [float(object_sdf(o, np.asarray(light.position)[None])[0]) for o in scene.objects]
    return float(np.clip(np.median(np.abs(d)), 0.5, 20.0))


def _clip_range(scene: Scene) -> tuple[float, float]:
    """The same near / far planes as the MuJoCo back-end (relative to the scene's size)."""
    extent = max(scene_extent(scene), 1.0)
    return min(0.05 / extent, 0.01) * extent, 4.0 * extent


# ---------------------------------------------------------------- bpy


def _import_bpy():
    try:
        import bpy
    except ImportError as e:
        raise InputError(f"the blender renderer needs the bpy package ({e}): {INSTALL_HINT}") from None
    if bpy.app.version < (5, 0, 0):
        raise InputError(f"the blender renderer needs bpy 5 (found {bpy.app.version_string}): {INSTALL_HINT}")
    return bpy


@contextlib.contextmanager
def _blender_output_to(log: Path):
    """Blender prints a line per render straight to the process's stdout / stderr (C code, not Python's
    sys.stdout): send both file descriptors to a log file while it runs."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(log, "wb") as f:  # the latest call only: the log never grows
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def _log_tail(log: Path, n: int = 2000) -> str:
    try:
        return log.read_text(errors="replace")[-n:]
    except OSError:
        return ""


def _read_exr(path: Path) -> dict[str, np.ndarray]:
    """Every channel of a (multi-part) EXR, keyed by its full name, e.g. 'visynth.Depth.Z'."""
    out = {}
    with OpenEXR.File(str(path), separate_channels=True) as f:
        for part in f.parts:
            for name, channel in part.channels.items():
                out[name] = np.array(channel.pixels, dtype=np.float32)
    return out


def _channel(channels: dict[str, np.ndarray], suffix: str, path: Path) -> np.ndarray:
    for name, pixels in channels.items():
        if name.endswith(suffix):
            return pixels
    raise RuntimeError(f"{path}: Blender wrote no {suffix!r} channel (found {sorted(channels)})")


def _cycles_device(bpy) -> str:
    """'GPU' when Cycles finds a GPU (OptiX, CUDA, HIP, oneAPI, Metal; all of its devices used), else 'CPU'."""
    prefs = bpy.context.preferences.addons["cycles"].preferences
    for kind in ("OPTIX", "CUDA", "HIP", "ONEAPI", "METAL"):
        try:
            prefs.compute_device_type = kind
        except TypeError:  # not built into this bpy / this platform
            continue
        prefs.get_devices()
        if any(d.type == kind for d in prefs.devices):
            for d in prefs.devices:
                d.use = d.type == kind
            return "GPU"
    prefs.compute_device_type = "NONE"
    return "CPU"


class BlenderRenderer:
    """Renders frames of one Scene with Blender; see the module docstring. One open per process."""

    name = "blender"

    @staticmethod
    def check_camera(camera: PinholeCamera, settings=None) -> None:
        """Refuse, before any work, what this back-end cannot do: the intrinsics, or no bpy at all."""
        camera_params(camera)
        try:
            found = importlib.util.find_spec("bpy") is not None
        except ValueError:  # sys.modules["bpy"] is None: hidden on purpose
            found = False
        if not found:
            raise InputError(f"the blender renderer needs the bpy package: {INSTALL_HINT}")

    def __init__(self, scene: Scene, camera: PinholeCamera, settings: RenderSettings):
        global _open_renderer
        if settings.engine not in ENGINES:
            raise InputError(f"engine {settings.engine!r} is unknown; expected one of {', '.join(ENGINES)}")
        if len(scene.objects) > MAX_PASS_INDEX:
            raise InputError(
                f"scene {scene.name!r} has {len(scene.objects)} objects; "
                f"the blender renderer's object index pass holds at most {MAX_PASS_INDEX}"
            )
        self._params = camera_params(camera)  # validates the intrinsics before starting Blender
        bpy = _import_bpy()
        if _open_renderer is not None:
            raise InputError(
                "a BlenderRenderer is already open in this process (bpy is one global Blender "
                "instance); close() it first, or render in another process"
            )
        self._bpy = bpy
        self.scene, self.camera, self.settings = scene, camera, settings
        self._white_balance = white_balance_gains(illuminant_rgb(scene.lights, scene.ambient))  # one per scene
        self._tmp = Path(tempfile.mkdtemp(prefix="visynth_blender_"))
        self._tone_image = None
        self._log = self._tmp / "blender.log"
        _open_renderer = self
        try:
            with _blender_output_to(self._log):
                bpy.ops.wm.read_factory_settings(use_empty=True)
                self.device = _cycles_device(bpy)  # Cycles draws the ground truth for every engine
                self._build()
        except BaseException:
            self.close()
            raise

    # -- building -------------------------------------------------------------------------------

    def _build(self) -> None:
        bpy, scene = self._bpy, self.scene
        self._image_scene = bpy.context.scene
        self._image_scene.name = "visynth_image"
        self._gt_scene = bpy.data.scenes.new("visynth_ground_truth")
        objects = bpy.data.collections.new("visynth_objects")
        lights = bpy.data.collections.new("visynth_lights")
        self._image_scene.collection.children.link(objects)
        self._image_scene.collection.children.link(lights)
        self._gt_scene.collection.children.link(objects)  # same objects, no lights

        draw_all(m.texture for m in scene.materials)
        materials = {m.name: self._material(m) for m in scene.materials}
        for k, obj in enumerate(scene.objects):
            mat = scene.material(obj.material)
            mesh = self._mesh(obj.name, surface_mesh(obj), mat.texture.period_m)
            mesh.materials.append(materials[mat.name])
            ob = bpy.data.objects.new(obj.name, mesh)
            ob.location = obj.position
            x, y, z, w = obj.orientation
            ob.rotation_mode = "QUATERNION"
            ob.rotation_quaternion = (w, x, y, z)
            ob.pass_index = k + 1  # instance ids: 1-based object index, 0 = background
            objects.objects.link(ob)
        self._add_lights(lights)

        near, far = _clip_range(scene)
        self._far = far
        cam = bpy.data.cameras.new("visynth_camera")
        p = self._params
        cam.sensor_fit, cam.sensor_width, cam.lens = "HORIZONTAL", p.sensor_width_mm, p.lens_mm
        cam.shift_x, cam.shift_y = p.shift_x, p.shift_y
        cam.clip_start, cam.clip_end = near, far
        self._cam = bpy.data.objects.new("visynth_camera", cam)
        objects.objects.link(self._cam)

        for s in (self._image_scene, self._gt_scene):
            s.camera = self._cam
            r = s.render
            r.resolution_x, r.resolution_y, r.resolution_percentage = self.camera.width, self.camera.height, 100
            r.pixel_aspect_x, r.pixel_aspect_y = p.pixel_aspect_x, p.pixel_aspect_y
            r.use_persistent_data = True  # keep Cycles' scene between frames: only the camera moves
            r.film_transparent = False
            img = r.image_settings
            img.media_type = "MULTI_LAYER_IMAGE"
            img.file_format = "OPEN_EXR_MULTILAYER"
            img.color_depth = "32"  # half floats would round depth to ~1e-3 relative
            img.exr_codec = "NONE"
            # One interleaved part: Blender 5's default multi-part EXR fails to write when pixels are not
            # square ("Conflicting attributes ... pixelAspectRatio"), i.e. whenever fx != fy.
            img.use_exr_interleave = True
            s.view_settings.view_transform = "Standard"
            s.view_settings.look = "None"
            s.view_settings.exposure, s.view_settings.gamma = 0.0, 1.0
            s.view_layers[0].name = "visynth"
        self._image_scene.world = self._world()
        self._setup_image_engine()
        self._setup_ground_truth()

    def _mesh(self, name: str, sm: SurfaceMesh, period_m: float):
        mesh = self._bpy.data.meshes.new(name)
        F = len(sm.faces)
        mesh.vertices.add(len(sm.vertices))
        mesh.vertices.foreach_set("co", sm.vertices.astype(np.float32).ravel())
        mesh.loops.add(3 * F)
        mesh.loops.foreach_set("vertex_index", sm.faces.astype(np.int32).ravel())
        mesh.polygons.add(F)
        mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * F, 3, dtype=np.int32))
        mesh.polygons.foreach_set("use_smooth", sm.smooth)
        uv = mesh.uv_layers.new(name="uv_m")
        uv.data.foreach_set("uv", (sm.uv_m / period_m).astype(np.float32).ravel())
        mesh.update()
        if mesh.validate(verbose=False):
            raise RuntimeError(f"object {name!r}: Blender had to repair the generated mesh")
        return mesh

    def _material(self, m):
        bpy = self._bpy
        mat = bpy.data.materials.new(m.name)
        tex = m.texture
        mat.diffuse_color = (*tex.color_a, 1.0)  # what Workbench shows for untextured materials
        nt = mat.node_tree
        bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
        bsdf.inputs["Roughness"].default_value = m.roughness
        bsdf.inputs["Specular IOR Level"].default_value = m.specular
        if m.emission > 0:
            bsdf.inputs["Emission Strength"].default_value = m.emission
        if tex.kind == "flat":
            bsdf.inputs["Base Color"].default_value = (*tex.color_a, 1.0)
            bsdf.inputs["Emission Color"].default_value = (*tex.color_a, 1.0)
            return mat
        node = self._image_node(nt, f"tex_{m.name}", draw(tex) / 255.0)
        nt.links.new(node.outputs["Color"], bsdf.inputs["Base Color"])
        if m.emission > 0:
            nt.links.new(node.outputs["Color"], bsdf.inputs["Emission Color"])
        nt.nodes.active = node  # Workbench's texture colour mode draws the active image node
        if m.bump_m > 0:  # relief from the texture's own height field, on the same UVs
            h = self._image_node(nt, f"height_{m.name}", height(tex))
            bump = nt.nodes.new("ShaderNodeBump")
            bump.inputs["Distance"].default_value = m.bump_m
            bump.inputs["Strength"].default_value = 1.0
            nt.links.new(h.outputs["Color"], bump.inputs["Height"])
            nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
        return mat

    def _image_node(self, nt, name: str, values: np.ndarray):
        """An image texture node holding ``values`` (H x W x 3 or H x W, linear, 0-1), repeated across UVs."""
        n, w = values.shape[:2]
        image = self._bpy.data.images.new(name, width=w, height=n, alpha=False, float_buffer=values.ndim == 2)
        image.colorspace_settings.name = "Non-Color"  # the texture holds linear colours already
        rgba = np.ones((n, w, 4), np.float32)
        rgba[..., :3] = values[..., None] if values.ndim == 2 else values
        image.pixels.foreach_set(rgba.ravel())  # row 0 at v = 0, as MuJoCo (OpenGL) uploads it: the same phase
        image.pack()
        node = nt.nodes.new("ShaderNodeTexImage")
        node.image, node.interpolation, node.extension = image, "Linear", "REPEAT"
        return node

    def _world(self):
        world = self._bpy.data.worlds.new("visynth_world")
        world.color = self.scene.sky_color  # Workbench's background
        nt = world.node_tree
        bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
        sky = nt.nodes.new("ShaderNodeBackground")
        sky.inputs["Color"].default_value = (*self.scene.sky_color, 1.0)
        bg.inputs["Color"].default_value = (self.scene.ambient,) * 3 + (1.0,)
        path = nt.nodes.new("ShaderNodeLightPath")
        mix = nt.nodes.new("ShaderNodeMixShader")
        nt.links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
        nt.links.new(bg.outputs["Background"], mix.inputs[1])
        nt.links.new(sky.outputs["Background"], mix.inputs[2])
        out = next(n for n in nt.nodes if n.type == "OUTPUT_WORLD")
        nt.links.new(mix.outputs["Shader"], out.inputs["Surface"])
        return world

    def _add_lights(self, collection) -> None:
        from mathutils import Vector

        bpy = self._bpy
        shadows = self.settings.quality != "fast"
        for i, light in enumerate(self.scene.lights):
            if light.kind == "directional":
                data = bpy.data.lights.new(f"light_{i}", "SUN")
                data.energy = light.intensity * np.pi  # irradiance E lights albedo a to a * E / pi
            elif light.kind == "area":
                data = bpy.data.lights.new(f"light_{i}", "AREA")
                data.shape, (data.size, data.size_y) = "RECTANGLE", light.size
                # A Lambertian panel of power P gives P / (pi d^2) on its axis: ``intensity * pi`` at the reference.
                data.energy = light.intensity * np.pi**2 * point_light_reference_m(self.scene, light) ** 2
            else:
                data = bpy.data.lights.new(f"light_{i}", "POINT")
                # Power P gives irradiance P / (4 pi d^2): match ``intensity * pi`` at the reference distance.
                data.energy = light.intensity * 4.0 * np.pi**2 * point_light_reference_m(self.scene, light) ** 2
                data.shadow_soft_size = 0.05
            data.color = light.color
            data.use_shadow = bool(light.cast_shadows and shadows)
            ob = bpy.data.objects.new(f"light_{i}", data)
            ob.location = light.position
            ob.rotation_mode = "QUATERNION"
            ob.rotation_quaternion = Vector(light.direction).to_track_quat("-Z", "Y")  # lights shine along -z
            collection.objects.link(ob)

    def _setup_image_engine(self) -> None:
        s, settings = self._image_scene, self.settings
        s.render.engine = ENGINES[settings.engine]
        layer = s.view_layers[0]
        layer.use_pass_combined, layer.use_pass_z, layer.use_pass_object_index = True, False, False
        fast = settings.quality == "fast"
        if settings.engine == "cycles":
            c = s.cycles
            c.device = self.device
            c.samples = int(settings.samples)
            c.use_adaptive_sampling = False  # exactly ``samples`` per pixel
            c.use_denoising = bool(settings.denoise)
            if settings.denoise:
                c.denoiser = "OPENIMAGEDENOISE"
                c.denoising_input_passes = "RGB_ALBEDO_NORMAL"
            c.max_bounces = 2 if fast else 4
            c.diffuse_bounces = c.glossy_bounces = c.max_bounces
            c.use_animated_seed = False
        elif settings.engine == "eevee":
            s.eevee.taa_render_samples = int(settings.samples)
            s.eevee.use_shadows = not fast
        else:  # workbench
            shading = s.display.shading
            shading.light, shading.color_type = "STUDIO", "TEXTURE"
            shading.show_shadows = not fast
            options = [1, 5, 8, 11, 16, 32]
            aa = min(options, key=lambda k: abs(k - int(settings.samples)))
            s.display.render_aa = "OFF" if fast or aa == 1 else str(aa)
        s.render.filepath = str(self._tmp / "image.exr")

    def _setup_ground_truth(self) -> None:
        bpy, s = self._bpy, self._gt_scene
        s.render.engine = "CYCLES"
        c = s.cycles
        c.device = self.device
        c.samples, c.use_adaptive_sampling, c.use_denoising = 1, False, False
        c.max_bounces = 0
        c.pixel_filter_type, c.filter_width = "BOX", 0.01  # one ray through each pixel centre
        layer = s.view_layers[0]
        layer.use_pass_combined, layer.use_pass_z, layer.use_pass_object_index = False, True, True
        black = bpy.data.materials.new("visynth_ground_truth")
        nt = black.node_tree
        for n in list(nt.nodes):
            if n.type != "OUTPUT_MATERIAL":
                nt.nodes.remove(n)
        emit = nt.nodes.new("ShaderNodeEmission")
        emit.inputs["Strength"].default_value = 0.0
        nt.links.new(
            emit.outputs["Emission"], next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL").inputs["Surface"]
        )
        layer.material_override = black  # no textures, no light sampling: a pure ray cast
        s.render.filepath = str(self._tmp / "ground_truth.exr")

    # -- rendering ------------------------------------------------------------------------------

    def _frame_seed(self, T: np.ndarray) -> int:
        """Cycles' seed for one pose: the same (seed, pose) gives the same image; poses differ in noise."""
        key = np.ascontiguousarray(T, dtype=np.float64).tobytes().hex()
        return int(stream(int(self.settings.seed), "blender", "cycles", key).integers(0, 2**31 - 1))

    def _render(self, scene) -> dict[str, np.ndarray]:
        path = Path(scene.render.filepath)
        try:
            with _blender_output_to(self._log):
                self._bpy.ops.render.render(write_still=True, scene=scene.name)
        except RuntimeError as e:
            raise RuntimeError(f"Blender failed to render {scene.name}: {e}\n{_log_tail(self._log)}") from None
        if not path.is_file():
            raise RuntimeError(f"Blender wrote no {path}\n{_log_tail(self._log)}")
        try:
            return _read_exr(path)
        finally:
            path.unlink(missing_ok=True)

    def render(self, T_world_cam: np.ndarray) -> RenderedFrame:
        from mathutils import Matrix

        if self._bpy is None:
            raise RuntimeError("this BlenderRenderer is closed")
        T = np.asarray(T_world_cam, dtype=np.float64)
        self._cam.matrix_world = Matrix(cv_to_gl_pose(T).tolist())
        if self.settings.engine == "cycles":
            self._image_scene.cycles.seed = self._frame_seed(T)
        t0 = time.perf_counter()
        image = self._render(self._image_scene)
        t1 = time.perf_counter()
        truth = self._render(self._gt_scene)
        self.last_seconds = {"image": t1 - t0, "ground_truth": time.perf_counter() - t1}
        path = self._tmp
        linear = np.stack([_channel(image, f"Combined.{c}", path) for c in "RGB"], axis=-1)
        rgb = self._tone_map(linear) if self.settings.exposure == "auto" else linear_to_srgb_uint8(linear)
        instance = np.rint(_channel(truth, "Object Index.X", path)).astype(np.int32)
        z = _channel(truth, "Depth.Z", path)
        valid = (instance > 0) & np.isfinite(z) & (z > 0) & (z < self._far * 0.999)
        depth = np.where(valid, z, 0.0).astype(np.float32)
        instance = np.where(valid, instance, 0).astype(np.int32)
        return RenderedFrame(rgb, depth, instance)

    def _tone_map(self, linear: np.ndarray) -> np.ndarray:
        """Auto white balance, auto-exposure and the AgX view transform, as Blender applies them (its own
        OpenColorIO config): part of the light's colour cast is divided out (``sim.realism.white_balance_gains``),
        its log-average luminance is metered to middle grey, ``last_exposure_ev`` records it."""
        linear = linear * self._white_balance
        ev = metered_ev(linear)
        self.last_exposure_ev = ev
        s = self._image_scene
        s.view_settings.view_transform, s.view_settings.exposure = "AgX", ev
        H, W = linear.shape[:2]
        if self._tone_image is None:
            self._tone_image = self._bpy.data.images.new("visynth_tone", W, H, float_buffer=True, alpha=False)
        rgba = np.ones((H, W, 4), np.float32)
        rgba[..., :3] = np.flipud(linear)  # Blender images are stored bottom row first
        self._tone_image.pixels.foreach_set(rgba.ravel())
        out = self._tmp / "tone.png"
        settings = s.render.image_settings
        saved = settings.media_type, settings.file_format, settings.color_depth
        try:
            settings.media_type, settings.file_format, settings.color_depth = "IMAGE", "PNG", "8"
            with _blender_output_to(self._log):
                self._tone_image.save_render(str(out), scene=s)
        finally:
            settings.media_type, settings.file_format = saved[0], saved[1]
            settings.color_depth = saved[2]
            s.view_settings.view_transform, s.view_settings.exposure = "Standard", 0.0
        rgb = np.asarray(Image.open(out).convert("RGB"))
        out.unlink()
        return rgb

    def close(self) -> None:
        global _open_renderer
        bpy = getattr(self, "_bpy", None)
        if bpy is not None:
            self._bpy = None
            with _blender_output_to(Path(os.devnull)):
                bpy.ops.wm.read_factory_settings(use_empty=True)  # frees every mesh, image and scene
        if getattr(self, "_tmp", None) is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None
        if _open_renderer is self:
            _open_renderer = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
