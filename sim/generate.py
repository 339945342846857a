"""``visynth generate``: scene + trajectory + renderer -> one sequence on disk (``sim.sequence``).

The pipeline is a pure function of the config: the same config and seed give byte-identical files.
Rendering runs in this thread while ``sim.sequence.writer.FrameWriter`` encodes and writes the previous frames on
its own, so PNG compression and disk overlap with the GPU / llvmpipe work. Finished frames are skipped on a
re-run.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.io import claim_output, read_yaml_mapping, remove_temp_files
from visynth.base.seeding import stream
from visynth.imu_synth.params import load_imu_params
from visynth.scenes.description import Material, Texture
from visynth.scenes.families import FAMILIES, make_scene
from visynth.scenes.io import save_scene
from visynth.scenes.mesh import load_mesh
from visynth.scenes.user_assets import scatter
from visynth.sim.camera import PinholeCamera
from visynth.sim.formats.tum import read_tum
from visynth.sim.imu import parse_t_cam_imu, synthesize
from visynth.sim.motion import GENERATORS, MotionSettings, generate_trajectory
from visynth.sim.realism import RealismSettings, capture
from visynth.sim.render.base import BACKENDS, QUALITIES, RenderSettings, check_camera, open_renderer
from visynth.sim.sequence.layout import FORMAT_VERSION
from visynth.sim.sequence.meta import config_hash, package_versions, read_meta, update_meta, write_meta
from visynth.sim.sequence.writer import FrameWriter, clear_sequence, frame_done, write_poses
from visynth.sim.sparse.spec import parse_spec
from visynth.sim.sparse.store import check_recipe, sparsify_sequence
from visynth.sim.trajectory import fit_spline


@dataclass(frozen=True)
class GenerateConfig:
    preset: str = "indoor"
    trajectory: str = "handheld"
    frames: int = 30
    fps: float = 10.0
    width: int = 640
    height: int = 480
    fx: float | None = None  # default: width / 2 (TartanAir's 90 degree horizontal field of view)
    fy: float | None = None  # default: fx
    cx: float | None = None  # default: width / 2
    cy: float | None = None  # default: height / 2
    seed: int = 0  # motion, IMU noise and sparse draws (and the scene, unless scene_seed is set)
    scene_seed: int | None = None  # the procedural scene's seed; default: seed
    renderer: str = "mujoco"
    quality: str = "default"
    gl: str = "egl"
    samples: int = 16
    engine: str = "cycles"  # blender: cycles | eevee | workbench
    denoise: bool = False  # blender/cycles: OpenImageDenoise
    exposure: str = "auto"  # auto (metered per frame; Blender's AgX view) | fixed (the renderer's light as it is)
    clutter: float = 1.0  # small objects in the indoor / outdoor worlds (0 = none, 1 = lived-in, up to 5)
    realism: dict | None = None  # sim.realism.RealismSettings keys (noise, exposure, blur, depth artefacts)
    clearance: float = 0.25
    meshes: tuple[str, ...] = field(default_factory=tuple)  # extra mesh files placed in the scene
    assets: str | None = None  # a folder of meshes (+ assets.yaml) scattered into the scene (scenes.user_assets)
    trajectory_file: str | None = None  # a TUM file: fit a spline to it instead of generating a path
    imu: str | None = None  # an IMU preset name or a Kalibr imu.yaml path; None = no IMU
    imu_rate: float | None = None  # Hz; default: the preset's update_rate
    t_cam_imu: tuple[float, ...] | None = None  # 16 numbers (4x4) or tx ty tz qx qy qz qw; default sim.imu's rig
    imu_time_shift: float = 0.0  # Kalibr timeshift_cam_imu, s
    sparse: tuple[str, ...] = field(default_factory=tuple)  # PATTERN:POINTS[:SOURCE[:NAME]] specs

    def __post_init__(self) -> None:
        if self.preset not in FAMILIES:
            raise InputError(f"--preset {self.preset!r} is unknown; expected one of {', '.join(FAMILIES)}")
        if self.trajectory not in GENERATORS:
            raise InputError(f"--trajectory {self.trajectory!r} is unknown; expected one of {', '.join(GENERATORS)}")
        BACKENDS.check(self.renderer, "--renderer")
        if self.quality not in QUALITIES:
            raise InputError(f"--quality {self.quality!r} is unknown; expected one of {', '.join(QUALITIES)}")
        for name in ("frames", "width", "height"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
                raise InputError(f"--{name} must be a positive integer, got {v!r}")
        if not (isinstance(self.fps, (int, float)) and self.fps > 0):
            raise InputError(f"--fps must be positive, got {self.fps!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"--seed must be a non-negative integer, got {self.seed!r}")
        if self.scene_seed is not None and (not isinstance(self.scene_seed, int) or self.scene_seed < 0):
            raise InputError(f"--scene-seed must be a non-negative integer, got {self.scene_seed!r}")
        object.__setattr__(self, "meshes", tuple(self.meshes))
        object.__setattr__(self, "sparse", tuple(self.sparse))
        recipes = [check_recipe(s) for s in self.sparse]  # before any frame is rendered
        names = [r.name for r in recipes]
        if len(set(names)) != len(names):
            raise InputError(f"--sparse: two specs share a name ({names}); give one a NAME")
        if self.imu is None and any(r.source == "vio" for r in recipes):
            raise InputError("--sparse with the vio source runs a VIO on the IMU stream; add --imu PRESET (e.g. d435i)")
        if self.t_cam_imu is not None:
            object.__setattr__(self, "t_cam_imu", tuple(float(x) for x in np.asarray(self.t_cam_imu).ravel()))
        if self.imu is None and (self.imu_rate is not None or self.t_cam_imu is not None):
            raise InputError("--imu-rate / t_cam_imu need --imu PRESET")
        if self.imu_rate is not None and not self.imu_rate >= self.fps:
            raise InputError(f"--imu-rate {self.imu_rate} Hz is below the frame rate {self.fps} Hz")
        if self.imu is not None:  # the preset or imu.yaml and the rig, read and checked now, not after the frames
            params = load_imu_params(self.imu)
            if self.imu_rate is None and not params.update_rate >= self.fps:
                raise InputError(
                    f"--imu {self.imu}: its update_rate {params.update_rate:g} Hz is below the frame rate "
                    f"{self.fps:g} Hz; give --imu-rate"
                )
            parse_t_cam_imu(self.t_cam_imu)
        if not (isinstance(self.clutter, (int, float)) and 0.0 <= self.clutter <= 5.0):
            raise InputError(f"--clutter must be a number 0-5 (1 = lived-in), got {self.clutter!r}")
        self.camera()  # validates the intrinsics
        self.render_settings()  # validates engine, samples, gl
        if self.realism is not None:
            self.realism_settings()

    def camera(self) -> PinholeCamera:
        fx = float(self.fx) if self.fx is not None else self.width / 2.0
        fy = float(self.fy) if self.fy is not None else fx
        cx = float(self.cx) if self.cx is not None else self.width / 2.0
        cy = float(self.cy) if self.cy is not None else self.height / 2.0
        return PinholeCamera(fx, fy, cx, cy, self.width, self.height)

    def render_settings(self) -> RenderSettings:
        return RenderSettings(
            quality=self.quality,
            gl=self.gl,
            samples=self.samples,
            engine=self.engine,
            denoise=bool(self.denoise),
            seed=self.seed,
            exposure=self.exposure,
        )

    def realism_settings(self):
        if not isinstance(self.realism, dict):
            raise InputError("realism must be a mapping of sim.realism.RealismSettings keys")
        return RealismSettings.from_dict({"seed": self.seed, **self.realism}, source="realism")

    @property
    def duration_s(self) -> float:
        return self.frames / float(self.fps)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["meshes"] = list(self.meshes)
        d["sparse"] = list(self.sparse)
        d["t_cam_imu"] = None if self.t_cam_imu is None else list(self.t_cam_imu)
        return d

    @classmethod
    def from_file(cls, path: str | Path, **overrides) -> "GenerateConfig":
        return dataclass_from_mapping(cls, read_yaml_mapping(path, "generate config file"), str(path), **overrides)

    @classmethod
    def from_dict(cls, d: dict, source: str = "config") -> "GenerateConfig":
        return dataclass_from_mapping(cls, d, source)


def build_scene(config: GenerateConfig):
    scene_seed = config.seed if config.scene_seed is None else config.scene_seed
    scene = make_scene(config.preset, scene_seed, config.clutter)
    if config.assets:
        scene, _placed, _skipped = scatter(scene, config.assets, scene_seed)
    if not config.meshes:
        return scene
    lo, hi = np.asarray(scene.free_space[0]), np.asarray(scene.free_space[1])
    rng = stream(scene_seed, "meshes")
    meshes = []
    for k, path in enumerate(config.meshes):
        # Each imported mesh stands on the floor at a seeded spot near the free-space edge.
        spot = rng.uniform(lo, hi)
        spot[2] = 0.0
        m = load_mesh(path, name=f"mesh_{k}_{Path(path).stem}", material="imported_mesh", position=tuple(spot))
        meshes.append(m)
    mat = Material("imported_mesh", Texture("noise", (0.8, 0.7, 0.5), (0.2, 0.15, 0.1), 0.3, seed=scene_seed))
    return replace(scene, objects=scene.objects + tuple(meshes), materials=scene.materials + (mat,))


def make_trajectory(config: GenerateConfig, scene):
    if config.trajectory_file:
        times, poses = read_tum(config.trajectory_file)
        return fit_spline(times - times[0], poses)  # the sequence clock starts at the file's first pose
    return generate_trajectory(
        scene, MotionSettings(config.trajectory, config.duration_s, config.clearance), config.seed
    )


def missing_sparse_sets(out: Path, specs) -> list[str]:
    """The spec strings whose sparse set the sequence's meta.json does not list (yet)."""
    done = (read_meta(out) or {}).get("sparse", {})
    return [text for text in specs if parse_spec(text)[0] not in done]


def _make_sparse_sets(out: Path, specs, progress: bool) -> None:
    for text in specs:
        name, pattern, points, source = parse_spec(text)
        sparsify_sequence(out, name, pattern, points, source, progress=progress)


def _prepare_dir(out: Path, config_d: dict, chash: str, overwrite: bool) -> bool:
    """Check the out dir; returns True when it already holds this sequence, complete."""
    meta = read_meta(out) if out.exists() else None
    if meta is None:
        if out.exists() and any(p for p in out.iterdir() if not p.name.startswith(".")):
            raise InputError(
                f"{out}: the folder is not empty and holds no visynth sequence; choose an empty or new folder"
            )
        return False
    if meta.get("config_hash") != chash:
        if not overwrite:
            raise InputError(
                f"{out}: holds a different sequence (config hash {meta.get('config_hash')} != {chash}); "
                "use another --out, or --overwrite to replace it"
            )
        clear_sequence(out)
        return False
    if meta.get("status") == "complete":
        if overwrite:
            clear_sequence(out)
            return False
        return True
    return False


@dataclass(frozen=True)
class GenerateResult:
    path: Path
    rendered: int  # frames rendered by this call
    resumed: int  # frames found finished on disk and kept
    already_complete: bool


def generate(config: GenerateConfig, out: str | Path, overwrite: bool = False, progress: bool = True) -> GenerateResult:
    out = claim_output(out, "--out")
    config_d = config.to_dict()
    chash = config_hash(config_d)
    if _prepare_dir(out, config_d, chash, overwrite):
        missing = missing_sparse_sets(out, config.sparse)
        if not missing:
            return GenerateResult(out, 0, config.frames, True)
        _make_sparse_sets(out, missing, progress)  # killed after the frames, before its sparse sets
        return GenerateResult(out, 0, config.frames, False)

    camera = config.camera()
    check_camera(config.renderer, camera, config.render_settings())
    scene = build_scene(config)
    # The path is planned on a second thread while this one opens the renderer (it compiles the scene and
    # draws its textures): the two largest parts of a sequence's set-up overlap. Renders stay on this thread.
    with ThreadPoolExecutor(1, thread_name_prefix="plan") as pool:
        planned = pool.submit(make_trajectory, config, scene)
        renderer = open_renderer(config.renderer, scene, camera, config.render_settings())
    try:
        todo = _write_sequence(config, out, config_d, chash, camera, scene, planned.result(), renderer, progress)
    finally:
        renderer.close()
    if config.imu is not None:
        synthesize(out, config.imu, config.imu_rate, config.seed, config.t_cam_imu, config.imu_time_shift)
    update_meta(out, status="complete")
    # Sparse sets are derived from the finished frames (each written atomically); a re-run after a kill
    # in this step finds the sequence complete and makes only the sets meta.json does not list yet.
    _make_sparse_sets(out, config.sparse, progress)
    return GenerateResult(out, len(todo), config.frames - len(todo), False)


def _write_sequence(
    config, out: Path, config_d: dict, chash: str, camera, scene, traj, renderer, progress
) -> list[int]:
    """The sequence's files, the frames last; returns the frame indices rendered now (the rest were on disk)."""
    times = traj.t_start + np.arange(config.frames, dtype=np.float64) / float(config.fps)
    if times[-1] > traj.t_end + 1e-9:
        raise InputError(
            f"{config.frames} frames at {config.fps} fps need {config.duration_s:.3f} s, but the "
            f"trajectory covers only {traj.t_end - traj.t_start:.3f} s"
        )
    poses = traj.poses(times)
    # Everything that can refuse the input has run: only now does anything touch the disk.
    out.mkdir(parents=True, exist_ok=True)
    remove_temp_files(out)
    meta = {
        "format_version": FORMAT_VERSION,
        "status": "in_progress",
        "config": config_d,
        "config_hash": chash,
        "intrinsics": camera.to_dict(),
        "fps": float(config.fps),
        "num_frames": config.frames,
        "seeds": {"root": config.seed, "streams": "base.seeding.stream(root, name...)"},
        "scene": {"name": scene.name, "family": scene.family, "file": "scene.json", "objects": len(scene.objects)},
        "renderer": {
            "name": config.renderer,
            "quality": config.quality,
            **(
                {"samples": config.samples, "engine": config.engine, "denoise": bool(config.denoise)}
                if config.renderer == "blender"
                else {}
            ),
        },
        **({"realism": {"settings": config.realism_settings().to_dict()}} if config.realism is not None else {}),
        "conventions": {
            "depth": "planar depth along the optical axis, float32 metres, 0 = no surface",
            "pose_left.txt": "TartanAir: tx ty tz qx qy qz qw, NED world (x, -y, -z of visynth's z-up world), "
            "body x forward y right z down",
            "trajectory.json": "T_world_cam, world z up, camera OpenCV (x right, y down, z forward)",
            "time": "seconds; frame k at times.txt[k]",
            "instance ids": "seg_left: 1-based index into scene.json objects, 0 = background",
        },
        "versions": package_versions(),
    }
    write_meta(out, meta)  # first: from now on the folder is this sequence, in progress (resumable)
    save_scene(scene, out / "scene.json")
    traj.save(out / "trajectory.json")
    write_poses(out, times, poses)

    todo = [i for i in range(config.frames) if not frame_done(out, i)]
    if todo:
        if getattr(renderer, "device", None):
            update_meta(out, lambda m: m["renderer"].update(device=renderer.device))
        _render_frames(_frame_source(renderer, config, traj, times), out, todo, progress)
    return todo


def _frame_source(renderer, config: GenerateConfig, traj, times: np.ndarray):
    """frame index -> RenderedFrame: the renderer at the frame's pose, or, with realism settings, a
    capture with exposure, noise, motion blur, rolling shutter and depth artefacts (seeded per frame)."""
    if config.realism is None:
        poses = traj.poses(times)
        return lambda i: renderer.render(poses[i])
    settings = config.realism_settings()

    def pose_at(t: float) -> np.ndarray:  # blur / shutter times beyond the path's ends see its end pose
        return traj.poses([float(np.clip(t, traj.t_start, traj.t_end))])[0]

    return lambda i: capture(renderer.render, pose_at, float(times[i]), settings, key=i)[0]


def _render_frames(render, out: Path, todo: list[int], progress: bool) -> None:
    with FrameWriter(out) as writer:
        for i in tqdm(todo, desc=f"render {out.name}", unit="frame", disable=not progress):
            writer.put(i, render(i))
