"""MuJoCo back-end: the Scene becomes an MjSpec (geoms, textures, materials, lights), rendered offscreen.

Per frame it makes two passes: the shaded RGB image, and a segmentation pass whose depth buffer is also
read (MuJoCo's own renderer reads depth from that pass: flat colours give the most exact depth), so a frame
costs two renders, not three. Depth comes from MuJoCo's reversed-Z float buffer and is converted to planar
metric depth with the same projection constants MuJoCo uses.

Intrinsics are exact: focal length and principal point are given in pixels (``focal_pixel``,
``principal_pixel`` with ``sensor_size`` = the image size), so an off-centre principal point renders right.
MuJoCo's camera has one focal length for both axes' pixel pitch, so fx != fy is refused.

``exposure='auto'`` meters each shaded frame with Cycles' meter (``sim.realism.metered_ev``) and re-exposes
its 8-bit image by that gain, within +-3 EV (``MUJOCO_AUTO_EXPOSURE_LIMIT_EV``). MuJoCo's rasteriser has no
linear-light buffer to tone-map, so what was near white clips, as on a camera without a highlight roll-off.
Its frames are not white-balanced: lit mostly by the white ambient, they carry little of the lamps' cast
(docs/worlds.md).
"""

from __future__ import annotations

import ctypes
import functools
import importlib
import importlib.util
import logging
import os
import sys
import threading

import numpy as np

from visynth.base.errors import InputError
from visynth.scenes.description import Light, Scene, TriangleMesh
from visynth.scenes.geometry import scene_extent
from visynth.scenes.tessellate import box_surface
from visynth.scenes.textures import draw, draw_all
from visynth.sim.camera import PinholeCamera
from visynth.sim.frames import cv_to_gl_pose, quat_xyzw_to_wxyz
from visynth.sim.realism import auto_expose_srgb8, linear_to_srgb, linear_to_srgb_uint8
from visynth.sim.render.base import RenderedFrame, RenderSettings


def _load_triton_before_mesa() -> None:
    """Mesa's software OpenGL (llvmpipe) and Triton each carry their own LLVM, and loading Triton's after Mesa's
    kills the process (SIGSEGV in ``triton._C.libtriton``). torch imports Triton lazily (torchvision and timm
    do, through torch._dynamo), so a process that renders and then loads a depth network would die. The other
    order is safe, so Triton's LLVM goes first wherever Triton is installed (CUDA builds of torch)."""
    if importlib.util.find_spec("triton") is None:
        return
    try:
        importlib.import_module("triton._C.libtriton")
    except Exception as e:  # a broken Triton install is torch's business, not the renderer's; but say so
        logging.getLogger(__name__).warning(
            "could not preload Triton's LLVM before Mesa's (%s: %s); importing torchvision/timm after rendering "
            "in this process may crash",
            type(e).__name__,
            e,
        )


@functools.cache  # once per process: one import, one warning at most
def _load_triton_once() -> None:
    _load_triton_before_mesa()


def import_mujoco(gl: str):
    """``import mujoco`` on the GL platform ``gl`` (egl | osmesa), Triton's LLVM first (see above)."""
    _load_triton_once()
    current = os.environ.get("MUJOCO_GL")
    if current is None:
        os.environ["MUJOCO_GL"] = gl
        os.environ.setdefault("PYOPENGL_PLATFORM", gl)
    elif current != gl:
        if "mujoco" in sys.modules:
            raise InputError(
                f"MuJoCo was already started with MUJOCO_GL={current}; cannot switch to {gl} in one process"
            )
        os.environ["MUJOCO_GL"] = gl
        os.environ["PYOPENGL_PLATFORM"] = gl
    import mujoco

    return mujoco


_GL_CONTEXTS = threading.local()
MUJOCO_AUTO_EXPOSURE_LIMIT_EV = 3.0  # past 8x, an 8-bit frame's shadows would show their quantisation steps


def _open_gl_context(mujoco, width: int, height: int):
    """This thread's offscreen GL context, made current. One context serves every renderer the thread opens:
    on llvmpipe the first MjrContext on a fresh GL context compiles its shaders (~0.25 s of every sequence's
    set-up, measured), a later one on the same context ~0.05 s. MuJoCo renders into its own offscreen
    framebuffer, so EGL's context has no size; OSMesa's and GLFW's are kept per size."""
    gl = os.environ.get("MUJOCO_GL", "egl")
    key = gl if gl == "egl" else (gl, width, height)
    contexts = _GL_CONTEXTS.__dict__.setdefault("by_key", {})
    try:
        if key not in contexts:
            from mujoco import gl_context

            contexts[key] = gl_context.GLContext(width, height)
        contexts[key].make_current()
        return contexts[key]
    except Exception as e:  # the GL platform is missing or broken
        raise InputError(
            f"could not open an offscreen OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL')} ({e}); "
            "egl needs libegl1 + Mesa, osmesa needs the libosmesa6 package"
        ) from None


@functools.cache
def max_image_side(gl: str) -> int:
    """The largest image side this GL implementation renders offscreen: the smaller of its renderbuffer and
    viewport limits, queried from the thread's shared context (llvmpipe says 16384; GPUs differ)."""
    mujoco = import_mujoco(gl)
    _open_gl_context(mujoco, 1, 1)  # made current (and kept for the renderers)
    # The GL library PyOpenGL picked for this platform, called directly: importing OpenGL.GL costs ~1 s.
    from OpenGL.platform import PLATFORM

    renderbuffer, viewport = ctypes.c_int(), (ctypes.c_int * 2)()
    PLATFORM.GL.glGetIntegerv(0x84E8, ctypes.byref(renderbuffer))  # GL_MAX_RENDERBUFFER_SIZE
    PLATFORM.GL.glGetIntegerv(0x0D3A, viewport)  # GL_MAX_VIEWPORT_DIMS
    return int(min(renderbuffer.value, *viewport))


def check_camera(camera: PinholeCamera, settings: RenderSettings | None = None) -> None:
    """Refuse what MuJoCo's camera cannot render, before any work is done."""
    if camera.fx != camera.fy:
        raise InputError(
            f"the MuJoCo renderer cannot render fx != fy (got fx={camera.fx}, fy={camera.fy}): its camera has one "
            "focal length for square pixels; use equal focal lengths or another renderer"
        )
    gl = (settings or RenderSettings()).gl
    limit = max_image_side(gl)
    if max(camera.width, camera.height) > limit:
        raise InputError(
            f"--width {camera.width} --height {camera.height}: MuJoCo's offscreen framebuffer "
            f"(MUJOCO_GL={gl}) holds at most {limit} x {limit} pixels; choose a smaller image"
        )


def light_settings(mujoco, light: Light, quality: str) -> dict:
    """A scene light as MuJoCo's: an area light becomes a spot at its centre, shining along its normal over
    a wide cone (without shadows); a light with ``falloff_m`` falls off with the inverse square beyond it (attenuation
    c0 + c2 d^2 with c0 + c2 f^2 = 1, and c0 = 0.3 so that it stays bounded next to the lamp)."""
    kind = {
        "directional": mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        "point": mujoco.mjtLightType.mjLIGHT_POINT,
        "area": mujoco.mjtLightType.mjLIGHT_SPOT,
    }[light.kind]
    out = dict(
        type=kind,
        pos=list(light.position),
        dir=list(light.direction),
        diffuse=[c * light.intensity for c in light.color],
        specular=[0.1, 0.1, 0.1],
        # An area light's spot spans a 170 degree cone: its shadow map would be coarse and smeared, and on
        # software GL it costs a full extra render per frame (3x slower); Cycles draws its shadows.
        castshadow=bool(light.cast_shadows and quality != "fast" and light.kind != "area"),
    )
    if light.falloff_m > 0 and light.kind != "directional":
        out["attenuation"] = [0.3, 0.0, 0.7 / light.falloff_m**2]
    if light.kind == "area":
        out["cutoff"], out["exponent"] = 85.0, 1.0
    return out


def build_spec(mujoco, scene: Scene, camera: PinholeCamera, quality: str):
    """Scene -> MjSpec. Geom k is object k, so geom ids map to instance ids by +1."""
    spec = mujoco.MjSpec()
    spec.modelname = scene.name
    extent = max(scene_extent(scene), 1.0)
    spec.stat.extent = extent
    spec.stat.center = [0.0, 0.0, 0.0]
    vis = spec.visual
    vis.global_.offwidth = max(camera.width, 1)
    vis.global_.offheight = max(camera.height, 1)
    # Clip planes relative to the extent: 5 cm near plane indoors, far plane beyond the whole scene.
    vis.map.znear = min(0.05 / extent, 0.01)
    vis.map.zfar = 4.0
    vis.quality.offsamples = 0 if quality == "fast" else 4
    vis.quality.shadowsize = 0 if quality == "fast" else 4096
    vis.headlight.active = 1  # ambient only (diffuse 0): MuJoCo applies ambient through the headlight
    vis.headlight.ambient = [scene.ambient] * 3
    vis.headlight.diffuse = [0.0, 0.0, 0.0]
    vis.headlight.specular = [0.0, 0.0, 0.0]
    sky = spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT,
        width=8,
        height=8,
        rgb1=list(scene.sky_color),
        rgb2=list(scene.sky_color),
    )
    del sky
    draw_all(mat.texture for mat in scene.materials)
    for mat in scene.materials:
        tex = mat.texture
        kwargs = dict(
            name=mat.name,
            specular=mat.specular,
            shininess=1.0 - mat.roughness,
            reflectance=0.0,
            emission=min(mat.emission, 1.0),
        )
        # MuJoCo's shading is display-referred (no sRGB encoding of its output), so it gets the colours
        # sRGB-encoded, as real-time renderers take albedo textures: then a lit albedo shows as Cycles shows it.
        if tex.kind == "flat":
            spec.add_material(rgba=[*linear_to_srgb(np.asarray(tex.color_a)), 1.0], **kwargs)
            continue
        image = linear_to_srgb_uint8(draw(tex))
        t = spec.add_texture(
            name=f"tex_{mat.name}",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            width=image.shape[1],
            height=image.shape[0],
            nchannel=3,
        )
        t.data = image.tobytes()
        # Boxes are meshes whose UVs already count texture tiles (scenes.tessellate); round primitives use
        # MuJoCo's uniform mapping at the same world scale.
        m = spec.add_material(
            rgba=[1.0, 1.0, 1.0, 1.0], texuniform=True, texrepeat=[1.0 / tex.period_m, 1.0 / tex.period_m], **kwargs
        )
        spec.add_material(
            rgba=[1.0, 1.0, 1.0, 1.0], texrepeat=[1.0, 1.0], **{**kwargs, "name": f"{mat.name}__uv"}
        ).textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex_{mat.name}"
        m.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex_{mat.name}"
    body = spec.worldbody
    for obj in scene.objects:
        common = dict(
            name=obj.name,
            pos=list(obj.position),
            quat=list(quat_xyzw_to_wxyz(obj.orientation)),
            material=obj.material,
            contype=0,
            conaffinity=0,
        )
        if isinstance(obj, TriangleMesh):
            spec.add_mesh(
                name=f"mesh_{obj.name}", uservert=obj.vertices.ravel().tolist(), userface=obj.faces.ravel().tolist()
            )
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"mesh_{obj.name}", **common)
        elif obj.shape == "box":
            tex = scene.material(obj.material).texture
            v, f, uv = box_surface(np.asarray(obj.size), tex.period_m)
            spec.add_mesh(
                name=f"mesh_{obj.name}",
                uservert=v.ravel().tolist(),
                userface=f.ravel().tolist(),
                usertexcoord=uv.ravel().tolist(),
            )
            if tex.kind != "flat":
                common["material"] = f"{obj.material}__uv"
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"mesh_{obj.name}", **common)
        else:
            gtype = {
                "box": mujoco.mjtGeom.mjGEOM_BOX,
                "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
                "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
            }[obj.shape]
            size = list(obj.size) + [0.0] * (3 - len(obj.size))
            body.add_geom(type=gtype, size=size, **common)
    for i, light in enumerate(scene.lights):
        body.add_light(name=f"light_{i}", **light_settings(mujoco, light, quality))
    # principal_pixel is the image centre's offset from the principal point, in pixels (measured: both axes
    # take centre - c). Our pixel centres sit at integer coordinates, so the centre is ((W-1)/2, (H-1)/2).
    body.add_camera(
        name="cam",
        resolution=[camera.width, camera.height],
        sensor_size=[float(camera.width), float(camera.height)],
        focal_pixel=[camera.fx, camera.fy],
        principal_pixel=[(camera.width - 1) / 2.0 - camera.cx, (camera.height - 1) / 2.0 - camera.cy],
    )
    return spec


class MujocoRenderer:
    name = "mujoco"
    check_camera = staticmethod(check_camera)

    def __init__(self, scene: Scene, camera: PinholeCamera, settings: RenderSettings):
        mujoco = import_mujoco(settings.gl)
        self._mj = mujoco
        self.scene, self.camera, self.settings = scene, camera, settings
        self.model = build_spec(mujoco, scene, camera, settings.quality).compile()
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        check_camera(camera, settings)
        self._gl = _open_gl_context(mujoco, camera.width, camera.height)
        self._ctx = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scn = mujoco.MjvScene(self.model, maxgeom=len(scene.objects) + 100)
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = 0
        self._rect = mujoco.MjrRect(0, 0, camera.width, camera.height)
        H, W = camera.height, camera.width
        self._rgb = np.empty((H, W, 3), np.uint8)
        self._seg = np.empty((H, W, 3), np.uint8)
        self._zbuf = np.empty((H, W), np.float32)
        extent = self.model.stat.extent
        near = np.float32(self.model.vis.map.znear * extent)
        far = np.float32(self.model.vis.map.zfar * extent)
        # Reversed-Z: window z = c + d / z_eye in MuJoCo's projection; invert it in float64.
        c = -(far + near) / (far - near)
        d = -(np.float32(2) * far * near) / (far - near)
        self._c = float(np.float32(-0.5) * c - np.float32(0.5))
        self._d = float(np.float32(-0.5) * d)
        self._far = float(far)
        # geom id -> instance id (object k is geom k; instance ids are 1-based, 0 = background)
        self._geom_to_instance = np.arange(1, self.model.ngeom + 1, dtype=np.int32)
        self._lut: np.ndarray | None = None  # segment id + 1 -> instance id (_segment_lut)

    def _segment_ids(self) -> np.ndarray:
        """The segmentation pass's colours as MuJoCo segment ids + 1 (0 = background), rows as GL reads them."""
        seg = self._seg
        ids = seg[..., 0].astype(np.int32)
        ids |= seg[..., 1].astype(np.int32) << 8
        if self._scn.ngeom >= 1 << 16:  # a third byte only past 65,535 drawn geoms
            ids |= seg[..., 2].astype(np.int32) << 16
        return np.minimum(ids, self._scn.ngeom, out=ids)

    def _segment_lut(self) -> np.ndarray:
        """Segment id + 1 -> instance id. mjv_updateScene adds the same geoms in the same order on every frame of
        a static scene (it culls nothing), so the table is built once; a change in their number rebuilds it."""
        mj = self._mj
        if self._lut is None or len(self._lut) != self._scn.ngeom + 1:
            lut = np.zeros(self._scn.ngeom + 1, dtype=np.int32)
            for g in range(self._scn.ngeom):
                geom = self._scn.geoms[g]
                if geom.segid >= 0 and geom.objtype == mj.mjtObj.mjOBJ_GEOM and 0 <= geom.objid < self.model.ngeom:
                    lut[geom.segid + 1] = self._geom_to_instance[geom.objid]
            self._lut = lut
        return self._lut

    def _set_pose(self, T_world_cam: np.ndarray) -> None:
        T_gl = cv_to_gl_pose(np.asarray(T_world_cam, dtype=np.float64))
        self.data.cam_xpos[0] = T_gl[:3, 3]
        self.data.cam_xmat[0] = T_gl[:3, :3].ravel()

    def render(self, T_world_cam: np.ndarray) -> RenderedFrame:
        mj = self._mj
        self._gl.make_current()
        # The GL context is shared with the thread's other renderers: bind this one's framebuffer.
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._set_pose(T_world_cam)
        mj.mjv_updateScene(
            self.model, self.data, self._opt, self._pert, self._cam, mj.mjtCatBit.mjCAT_ALL.value, self._scn
        )
        mj.mjr_render(self._rect, self._scn, self._ctx)
        mj.mjr_readPixels(self._rgb, None, self._rect, self._ctx)
        rgb = np.flipud(self._rgb).copy()
        if self.settings.exposure == "auto":
            rgb, self.last_exposure_ev = auto_expose_srgb8(rgb, MUJOCO_AUTO_EXPOSURE_LIMIT_EV)
        # Segmentation pass: flat id colours; its depth buffer gives the depth.
        flags = self._scn.flags
        flags[mj.mjtRndFlag.mjRND_SEGMENT] = True
        flags[mj.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            mj.mjr_render(self._rect, self._scn, self._ctx)
            mj.mjr_readPixels(self._seg, self._zbuf, self._rect, self._ctx)
        finally:
            flags[mj.mjtRndFlag.mjRND_SEGMENT] = False
            flags[mj.mjtRndFlag.mjRND_IDCOLOR] = False
        instance = self._segment_lut()[self._segment_ids()][::-1].copy()  # GL rows run bottom-up
        # depth = d / (z + c) in float64, in place; no surface (id 0), at or past the far plane: 0.
        depth = self._zbuf[::-1].astype(np.float64)
        depth += self._c
        with np.errstate(divide="ignore"):
            np.divide(self._d, depth, out=depth)
        depth[(instance == 0) | ~(depth < self._far * 0.999)] = 0.0  # ~(<) also catches inf and nan
        depth = depth.astype(np.float32)
        return RenderedFrame(rgb, depth, instance)

    def close(self) -> None:
        if getattr(self, "_gl", None) is not None:
            self._gl.make_current()
            self._ctx.free()  # the GL context itself stays, shared (_open_gl_context)
            self._gl = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
