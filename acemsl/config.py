"""Typed, validated configuration with the paper's defaults.

Every config is a pydantic model: a bad value is rejected on load with a :class:`ConfigError`
that names the field (dotted path), the allowed range and the value given. YAML files under
``configs/`` load into these models with :func:`load_config`.

Paper references: room 5x5x3 m ("Settings"), Table domainR (domain randomisation), decision
period 10 Hz (our choice: the paper does not state Unity's decision period; the deployed Tello
loop ran at about 10 Hz).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
import typing
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator

__all__ = [
    "ConfigError",
    "SimConfig",
    "CameraRandomiseConfig",
    "AppearanceRandomiseConfig",
    "RandomiseConfig",
    "RewardConfig",
    "EnvConfig",
    "CurriculumConfig",
    "PPOConfig",
    "NetworkConfig",
    "EncoderConfig",
    "NearSpotConfig",
    "StartNearConfig",
    "StartLowConfig",
    "CoverageConfig",
    "ApproachConfig",
    "SeparationConfig",
    "AuxTargetConfig",
    "TeacherConfig",
    "StageConfig",
    "SACTrainConfig",
    "TrainConfig",
    "CloneConfig",
    "RecipeConfig",
    "VelocityConfig",
    "QuadrotorConfig",
    "load_config",
    "parse_room",
    "validate",
]


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of its allowed range."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


def _named_ranges(v, named: dict[str, dict]):
    """A randomisation's settings: a mapping as given, or the name of one of ``named`` (e.g. ``"training"``)."""
    if isinstance(v, str):
        if v not in named:
            raise ValueError("expected a mapping of settings or " + " or ".join(repr(k) for k in named))
        return dict(named[v])
    return v


def _range(lo: float, hi: float) -> dict[str, Any]:
    """Field bounds, also recorded in the schema so that error messages can quote them."""
    return {"ge": lo, "le": hi, "json_schema_extra": {"allowed": f"[{lo}, {hi}]"}}


def _positive(hi: float) -> dict[str, Any]:
    """Bounds (0, hi] of an extension's switch (its share or weight: absent is off, so 0 is not allowed)."""
    return {"gt": 0.0, "le": hi, "json_schema_extra": {"allowed": f"(0, {hi:g}]"}}


class _Extension(_Strict):
    """The settings of an extension (not in the paper): a sub-config that is absent (None, off) by
    default, so that the paper's config reads as the paper. ``_INTERVALS``: the bounds of its
    ``[min, max]`` interval fields."""

    _INTERVALS: ClassVar[dict[str, tuple[float, float]]] = {}

    @field_validator("*")
    @classmethod
    def _interval(cls, v, info: ValidationInfo):
        bounds = cls._INTERVALS.get(info.field_name)
        return v if bounds is None else _check_interval(info.field_name, v, *bounds)


def _same(a, b) -> bool:
    """Equal as config values (a YAML list equals the tuple it validates to)."""
    norm = lambda v: tuple(v) if isinstance(v, (list, tuple)) else v  # noqa: E731
    return norm(a) == norm(b)


def _legacy(data, at: str, new: str, model: type[BaseModel], keys: dict[str, str], switch: str | None, what: str):
    """Map an extension's legacy flat keys (before the sub-configs) onto its sub-config ``new``.

    ``keys``: legacy key -> field of ``model``; ``switch``: the legacy key that turned the extension
    on (its share or weight; 0 or None: off), or None where any non-default setting did
    (``net.encoder``). A legacy key that is also the new field's name (``near_spot: 0.3``) is
    legacy only when its value is a number, not a mapping or None. Legacy keys beside a new-form
    sub-config update it. With the extension off, a legacy setting is dropped when it is the old
    default (saved configs carry every field) and refused otherwise. ``at``: where the config sits
    in a TrainConfig, for the messages."""
    if not isinstance(data, dict):
        return data
    new_form = lambda v: v is None or isinstance(v, (dict, BaseModel))  # noqa: E731
    legacy = {k: data[k] for k in keys if k in data and not (k == new and new_form(data[k]))}
    if not legacy:
        return data
    data = {k: v for k, v in data.items() if k not in legacy}
    current = data.get(new)
    sub = current.model_dump() if isinstance(current, BaseModel) else dict(current) if isinstance(current, dict) else None
    given = {keys[k]: v for k, v in legacy.items() if k != switch}
    if switch is not None and switch in legacy:
        value = legacy[switch]
        sub = None if value is None or (not isinstance(value, str) and value == 0) else {**(sub or {}), keys[switch]: value}
    elif switch is None and sub is None and any(not _same(v, model.model_fields[f].default) for f, v in given.items()):
        sub = {}
    if sub is None:
        for k, v in legacy.items():
            f = keys[k]
            if k != switch and not _same(v, model.model_fields[f].default):
                raise ValueError(f"{at}.{k}: {what} now live in {at}.{new} ({at}.{new}.{f}); "
                                 f"set {at}.{new}.{keys[switch]} to turn it on")
    else:
        sub.update(given)
    data[new] = sub
    return data


_ROOM_RE = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*x\s*(\d+(?:\.\d+)?)\s*x\s*(\d+(?:\.\d+)?)\s*$")


def parse_room(room: str) -> tuple[float, float, float]:
    """``"5x5x3"`` -> (width_x, length_y, height_z) in metres; raises ConfigError when malformed."""
    m = _ROOM_RE.match(str(room))
    if not m:
        raise ConfigError(f"room: expected 'WxLxH' in metres such as '5x5x3', got {room!r}")
    w, l, h = (float(v) for v in m.groups())
    if not (3.0 <= w <= 20.0 and 3.0 <= l <= 20.0):
        raise ConfigError(f"room: width and length must be in [3, 20] m, got {room!r}")
    if not (2.0 <= h <= 6.0):
        raise ConfigError(f"room: height must be in [2, 6] m, got {room!r}")
    return w, l, h


class VelocityConfig(_Strict):
    """Velocity-tracking model (fast default), Tello-like limits."""

    v_max: float = Field(1.0, **_range(0.1, 5.0))
    yaw_rate_max: float = Field(1.745, **_range(0.1, 10.0))
    tau: float = Field(0.25, **_range(0.01, 2.0))
    tau_yaw: float = Field(0.1, **_range(0.01, 2.0))
    a_max: float = Field(3.0, **_range(0.1, 50.0))
    yaw_acc_max: float = Field(10.0, **_range(0.1, 100.0))


class QuadrotorConfig(_Strict):
    """6-DoF quadrotor of paper eq. (1) with a cascade velocity -> attitude -> rate controller."""

    v_max: float = Field(1.0, **_range(0.1, 5.0))
    yaw_rate_max: float = Field(1.745, **_range(0.1, 10.0))
    g: float = Field(9.81, **_range(9.0, 10.0))
    thrust_max: float = Field(19.62, **_range(10.0, 60.0))
    tilt_max: float = Field(0.6, **_range(0.05, 1.2))
    body_rate_max: float = Field(6.0, **_range(0.5, 30.0))
    k_vel: float = Field(3.0, **_range(0.1, 20.0))
    k_att: float = Field(12.0, **_range(0.5, 100.0))
    tau_rate: float = Field(0.03, **_range(0.001, 0.5))
    substep: float = Field(0.002, **_range(0.0005, 0.01))


#: The camera ranges meant for training (``SimConfig.randomise.camera``); the robustness table's
#: held-out sets (:mod:`acemsl.robustness`); ``SimConfig.randomise.camera="training"`` names them draw from beyond them only.
TRAINING_CAMERA: dict = {
    "exposure_stops": (0.0, 0.5),  # gain 0.71-1.41
    "exposure_jitter_stops": 0.03,
    "white_balance_stops": (0.0, 0.3),  # per channel 0.81-1.23
    "gamma_stops": (0.0, 0.3),  # gamma 0.81-1.23
    "brightness": (0.0, 15.0),
    "noise_sigma": (0.0, 6.0),
    "exposure_time": (0.0, 0.02),
    "defocus_sigma": (0.0, 0.7),
    "jpeg_quality": (40, 95),
}


class CameraRandomiseConfig(_Strict):
    """Camera randomisation, an extension (not in the paper): what a real camera does to the frames.

    Applied to every rendered frame by :mod:`acemsl.sim.camera_effects` where the environment
    produces its observations, so training and evaluation both see it. Every effect is off by
    default (the frames are then the renderer's, byte for byte). Per episode and per camera (each
    drone's own), a draw from each range; per frame, fresh noise, the exposure flicker and the
    motion blur of the drone's own motion.

    A ``*_stops`` range ``(lo, hi)`` is a band of magnitudes in stops (log2 units) with a random
    sign: the factor is ``2 ** (s * m)``, ``m ~ U(lo, hi)``, ``s = +-1`` with equal probability; so
    ``(0, 0.26)`` gives factors in [0.83, 1.2] and ``(0.26, 0.5)`` factors beyond that band only,
    which is how held-out sets are built. ``brightness`` is the same kind of band, in 8-bit levels.
    Pixel lengths (defocus) are in pixels of the policy's image.
    """

    @model_validator(mode="before")
    @classmethod
    def _named(cls, v):
        """``"training"`` names the training ranges (:data:`TRAINING_CAMERA`)."""
        return _named_ranges(v, {"training": TRAINING_CAMERA})

    exposure_stops: tuple[float, float] = (0.0, 0.0)  # global gain (exposure, ISO), per episode
    exposure_jitter_stops: float = Field(0.0, **_range(0.0, 1.0))  # per-frame std of the gain (auto-exposure flicker)
    white_balance_stops: tuple[float, float] = (0.0, 0.0)  # one gain per channel R, G, B, per episode
    gamma_stops: tuple[float, float] = (0.0, 0.0)  # tone curve out = in ** gamma (on [0, 1]), per episode
    brightness: tuple[float, float] = (0.0, 0.0)  # additive offset (black level) in 8-bit levels, per episode
    noise_sigma: tuple[float, float] = (0.0, 0.0)  # Gaussian sensor noise std in 8-bit levels, per episode; fresh per frame
    # motion blur: the exposure time (s) over which the drone's own image-plane motion of the step smears the frame
    exposure_time: tuple[float, float] = (0.0, 0.0)
    blur_depth: float = Field(2.0, **_range(0.3, 20.0))  # m: scene distance assumed for the blur of translations
    defocus_sigma: tuple[float, float] = (0.0, 0.0)  # px: Gaussian blur of the lens, per episode
    jpeg_quality: tuple[int, int] | None = None  # IJG quality range [1, 100] of a JPEG round trip; None: no codec
    # the deployment's pipeline: render at render_scale x image_size (the square centre crop of the
    # 4:3 sensor), apply the effects at that resolution and resize bilinearly to image_size as
    # acemsl/deploy/fly.py does; 1: render at image_size
    render_scale: int = Field(1, **_range(1, 16))

    _INTERVALS: ClassVar[dict[str, tuple[float, float]]] = {
        "exposure_stops": (0.0, 3.0), "white_balance_stops": (0.0, 2.0), "gamma_stops": (0.0, 2.0),
        "brightness": (0.0, 128.0), "noise_sigma": (0.0, 64.0), "exposure_time": (0.0, 0.2),
        "defocus_sigma": (0.0, 4.0), "jpeg_quality": (1, 100),
    }

    @field_validator(*_INTERVALS)
    @classmethod
    def _interval(cls, v, info: ValidationInfo):
        if v is None:
            return v
        a, b = _check_interval(info.field_name, v, *cls._INTERVALS[info.field_name])
        return (int(a), int(b)) if info.field_name == "jpeg_quality" else (a, b)

    @property
    def enabled(self) -> bool:
        """True when any effect changes the frames."""
        return (any(self._nonzero(getattr(self, k)) for k in self._INTERVALS if k != "jpeg_quality")
                or self.exposure_jitter_stops > 0 or self.jpeg_quality is not None or self.render_scale > 1)

    @staticmethod
    def _nonzero(v) -> bool:
        return v is not None and max(v) > 0


TextureFamily = Literal["wood", "fabric", "paint", "tiles", "brick", "marble", "stripes", "terrazzo",
                        "checker", "dots", "crackle", "blotches", "patchwork", "noise", "parquet", "gradient"]
SurfaceKind = Literal["wall", "floor", "ceiling", "furniture"]


TRAINING_TEXTURE_FAMILIES = ("wood", "fabric", "paint", "tiles")
#: The families ``"training-wide"`` draws besides :data:`TRAINING_TEXTURE_FAMILIES`: strong contrast and
#: colour, which the first four (light patterns close to white) lack; none is a held-out family.
WIDE_TEXTURE_FAMILIES = ("checker", "dots", "crackle", "blotches", "patchwork", "noise", "parquet", "gradient")

#: The appearance ranges meant for training (``SimConfig.randomise.appearance``); the robustness
#: table's held-out sets (:data:`HELD_OUT_APPEARANCE`, :mod:`acemsl.robustness`) draw beyond them; ``SimConfig.randomise.appearance="training"`` names them.
TRAINING_APPEARANCE: dict = {
    "hue_shift_deg": (0.0, 25.0),
    "saturation_stops": (0.0, 0.5),
    "value_stops": (0.0, 0.4),
    "texture": 0.5,
    "texture_families": TRAINING_TEXTURE_FAMILIES,
    "texture_scale_stops": (0.0, 0.5),
    "target_saturation": (0.0, 0.25),
    "target_value": (0.85, 1.0),
    "light_yaw_deg": (0.0, 45.0),
    "light_elevation_deg": (0.0, 15.0),
    "light_warmth_stops": (0.0, 0.4),
    "light_intensity_stops": (0.0, 0.3),
}

#: :data:`TRAINING_APPEARANCE` with the texture families of :data:`WIDE_TEXTURE_FAMILIES` too
#: (``SimConfig.randomise.appearance="training-wide"``): the same bands and share of textured
#: surfaces, twelve families to draw from instead of four. Its own name, so that ``"training"``
#: and every table made with it keep their meaning.
TRAINING_APPEARANCE_WIDE: dict = {**TRAINING_APPEARANCE,
                                  "texture_families": TRAINING_TEXTURE_FAMILIES + WIDE_TEXTURE_FAMILIES}


class AppearanceRandomiseConfig(_Strict):
    """Appearance randomisation, an extension (not in the paper): the room's colours, textures and lights.

    Drawn per episode and environment by :mod:`acemsl.sim.appearance` from the world's generator,
    after every draw of the paper's Table domainR (so the paper's stream is the same with this off).
    Every setting is off by default (the frames are then the paper's, byte for byte). A surface is
    one colour group of the static scene: the walls, the floor, the ceiling, and each colour of the
    furniture (all its pieces of that colour together).

    Bands ``(lo, hi)`` are magnitudes with a random sign, as in :class:`CameraRandomiseConfig`: the
    change is ``s * m``, ``m ~ U(lo, hi)``, ``s = +-1``; ``*_stops`` bands are factors ``2 ** (s * m)``.
    A held-out set draws beyond the training bands only (``acemsl.sim.appearance.HELD_OUT_APPEARANCE``).
    """

    @model_validator(mode="before")
    @classmethod
    def _named(cls, v):
        """``"training"`` names the training ranges (:data:`TRAINING_APPEARANCE`), ``"training-wide"``
        the same with more texture families (:data:`TRAINING_APPEARANCE_WIDE`)."""
        return _named_ranges(v, {"training": TRAINING_APPEARANCE, "training-wide": TRAINING_APPEARANCE_WIDE})

    surfaces: tuple[SurfaceKind, ...] = ("wall", "floor", "ceiling", "furniture")  # the kinds randomised
    # colour of each surface: hue shift (degrees), saturation and value factors of its own colour...
    hue_shift_deg: tuple[float, float] = (0.0, 0.0)
    saturation_stops: tuple[float, float] = (0.0, 0.0)
    value_stops: tuple[float, float] = (0.0, 0.0)
    # ... or, for this share of the surfaces, a random colour: hue uniform, saturation and value from these ranges
    random_colour: float = Field(0.0, **_range(0.0, 1.0))
    random_saturation: tuple[float, float] = (0.0, 0.7)
    random_value: tuple[float, float] = (0.25, 0.95)
    # the share of the surfaces given a texture of the bank (multiplied by the surface's colour),
    # uniformly among the variants of ``texture_families``; the texture's period in metres is
    # scaled per episode by ``2 ** (s * m)``, m from ``texture_scale_stops``
    texture: float = Field(0.0, **_range(0.0, 1.0))
    texture_families: tuple[TextureFamily, ...] = Field(("wood", "fabric", "paint", "tiles"), min_length=1)
    texture_scale_stops: tuple[float, float] = (0.0, 0.0)
    # the target's tint (its tags' white: a tag printed on coloured paper; the black cells stay
    # black): hue uniform, saturation and value from these ranges; (0, 0) and (1, 1): white
    target_saturation: tuple[float, float] = (0.0, 0.0)
    target_value: tuple[float, float] = (1.0, 1.0)
    # each light (a key and a fill light, both directional): its azimuth and elevation change in
    # degrees (the elevation is kept within 10-90 degrees below the horizon), its colour
    # (warm: red up, blue down by half the stops each, at the same luminance; cool: the reverse) and
    # its intensity (a factor on top of the paper's light intensity I_v, which scales every light)
    light_yaw_deg: tuple[float, float] = (0.0, 0.0)
    light_elevation_deg: tuple[float, float] = (0.0, 0.0)
    light_warmth_stops: tuple[float, float] = (0.0, 0.0)
    light_intensity_stops: tuple[float, float] = (0.0, 0.0)

    _INTERVALS: ClassVar[dict[str, tuple[float, float]]] = {
        "hue_shift_deg": (0.0, 180.0), "saturation_stops": (0.0, 4.0), "value_stops": (0.0, 4.0),
        "random_saturation": (0.0, 1.0), "random_value": (0.0, 1.0), "texture_scale_stops": (0.0, 3.0),
        "target_saturation": (0.0, 1.0), "target_value": (0.2, 1.0), "light_yaw_deg": (0.0, 180.0),
        "light_elevation_deg": (0.0, 80.0), "light_warmth_stops": (0.0, 2.0), "light_intensity_stops": (0.0, 3.0),
    }

    @field_validator(*_INTERVALS)
    @classmethod
    def _interval(cls, v, info: ValidationInfo):
        return _check_interval(info.field_name, v, *cls._INTERVALS[info.field_name])

    @field_validator("surfaces", "texture_families")
    @classmethod
    def _distinct(cls, v, info: ValidationInfo):
        if len(set(v)) != len(v):
            raise ValueError(f"{info.field_name} must not repeat a name, got {list(v)}")
        return v

    @property
    def colours(self) -> bool:
        """True when the surfaces' colours change."""
        return self.random_colour > 0 or any(max(getattr(self, k)) > 0 for k in ("hue_shift_deg", "saturation_stops", "value_stops"))

    @property
    def textures(self) -> bool:
        """True when surfaces get textures (the model then holds the texture bank)."""
        return self.texture > 0

    @property
    def target(self) -> bool:
        """True when the target is tinted."""
        return max(self.target_saturation) > 0 or min(self.target_value) < 1

    @property
    def lights(self) -> bool:
        """True when the lights' direction, colour or intensity change."""
        return any(max(getattr(self, k)) > 0 for k in ("light_yaw_deg", "light_elevation_deg", "light_warmth_stops",
                                                       "light_intensity_stops"))

    @property
    def enabled(self) -> bool:
        """True when anything changes the frames (``surfaces`` empty: only the target and the lights)."""
        return (bool(self.surfaces) and (self.colours or self.textures)) or self.target or self.lights


class RandomiseConfig(_Strict):
    """Randomisation beyond the paper's Table domainR (which ``SimConfig`` keeps): the camera and the
    room's appearance."""

    camera: CameraRandomiseConfig = CameraRandomiseConfig()
    appearance: AppearanceRandomiseConfig = AppearanceRandomiseConfig()


class NearSpotConfig(_Extension):
    """Targets beside the hiding places (``SimConfig.near_spot``), an extension (absent: the paper's
    target distribution).

    The share ``share`` of the targets drawn for B go beside a random hiding spot of C instead, in
    the open: just outside the footprint of the spot's piece (``gap`` m beyond its edge, in a
    uniform direction), at the spot's height. They count as targets in plain view (not hidden).
    Meant to teach the low approach to furniture on targets that can be seen from afar.
    """

    share: float = Field(..., **_positive(1.0))
    gap: tuple[float, float] = (0.05, 0.4)

    _INTERVALS: ClassVar[dict[str, tuple[float, float]]] = {"gap": (0.0, 2.0)}


class StartNearConfig(_Extension):
    """Starts near the hidden target (``SimConfig.start_near``), an extension (absent: the paper's
    start area).

    In the share ``share`` of the episodes with a hidden target the drones start near it instead of
    in the start area: each drone in free space ``distance`` m (uniform) from the target's centre,
    in a uniform horizontal direction, ``height`` m (uniform) above or below it (kept 0.3 m from
    floor and ceiling), facing the target within +-``SimConfig.start_yaw_noise_deg``. A reverse
    curriculum for the last metres of the approach to hidden places (Florensa et al. 2017 start
    the agent near the goal too); the evaluation always starts in the start area.
    """

    share: float = Field(..., **_positive(1.0))
    distance: tuple[float, float] = (0.8, 2.0)
    height: tuple[float, float] = (-0.2, 0.8)

    _INTERVALS: ClassVar[dict[str, tuple[float, float]]] = {"distance": (0.3, 5.0), "height": (-2.0, 2.0)}


class StartLowConfig(_Extension):
    """Low starts (``SimConfig.start_low``), an extension (absent: the start area's 1 m).

    In the share ``share`` of the episodes (any target) the drones start low, each at a height
    drawn uniformly from ``height`` m, at the same place and heading. Most hiding spots can be seen
    only from low down (scripts/hidden_visibility.py), where the trained drones do not go: a
    curriculum over the height the search starts from. The evaluation always starts at 1 m.
    """

    share: float = Field(..., **_positive(1.0))
    height: tuple[float, float] = (0.3, 0.6)

    _INTERVALS: ClassVar[dict[str, tuple[float, float]]] = {"height": (0.2, 2.5)}


class SimConfig(_Strict):
    """The simulated world: room, swarm, camera, dynamics and domain randomisation (Table domainR)."""

    room: str = "5x5x3"
    layout_seed: int = Field(0, **_range(0, 2**31 - 1))
    # Extension, not in the paper (None = off = one room): a pool of furniture layouts, the layout
    # seeds first..last (inclusive, at most MAX_LAYOUT_POOL) of ``room``, all built into one model;
    # every episode draws its layout uniformly from the pool (acemsl.sim.world). Training across
    # rooms; evaluation names its own layout seeds (``acemsl eval --layout-seed``) and has no pool.
    layout_pool: tuple[int, int] | None = None
    # radius rd of the sphere set B(ct, rd) of targets in plain view; None: the layout's (0.5 m in 5x5x3)
    sphere_radius: float | None = Field(None, **_range(0.0, 5.0))
    # extensions, not in the paper (None = off = the paper's targets and starts): targets beside
    # the hiding places, starts near the hidden target, low starts
    near_spot: NearSpotConfig | None = None
    start_near: StartNearConfig | None = None
    start_low: StartLowConfig | None = None
    n_envs: int = Field(1, **_range(1, 16384))
    n_drones: int = Field(1, **_range(1, 8))
    image_size: int = Field(224, **_range(16, 512))
    dynamics: Literal["velocity", "quadrotor"] = "velocity"
    velocity: VelocityConfig = VelocityConfig()
    quadrotor: QuadrotorConfig = QuadrotorConfig()
    physics_dt: float = Field(0.02, **_range(0.001, 0.05))
    decision_period: int = Field(5, **_range(1, 50))
    collision_radius: float = Field(0.1, **_range(0.03, 0.3))
    # skip MuJoCo's collision check where no drone can touch anything this step (same results, faster)
    collision_broadphase: bool = True
    # Table domainR
    light_intensity: tuple[float, float] = (0.2, 1.0)
    target_scale: tuple[float, float] = (0.2, 0.3)
    target_yaw_deg: tuple[float, float] = (0.0, 360.0)
    start_noise_radius: float = Field(0.2, **_range(0.0, 0.3))
    start_yaw_noise_deg: float = Field(30.0, **_range(0.0, 180.0))
    # debugging outputs of the renderer
    render_depth: bool = False
    render_segmentation: bool = False
    render_workers: int = Field(1, **_range(1, 16))
    # "mujoco": the CPU path (MuJoCo and its OpenGL renderer, one model per environment);
    # "warp": MuJoCo Warp, every environment in one batched model on a Warp device (CUDA when
    # present, else the CPU), images as torch tensors on that device (acemsl.sim.warp;
    # pip install -e ".[gpu]"). render_workers applies to "mujoco" only.
    backend: Literal["mujoco", "warp"] = "mujoco"
    # extensions, off by default: the camera's effects on the frames (acemsl.sim.camera_effects) and
    # the room's appearance (acemsl.sim.appearance)
    randomise: RandomiseConfig = RandomiseConfig()

    @model_validator(mode="before")
    @classmethod
    def _legacy_keys(cls, data):
        """Configs written before the extensions' sub-configs (flat ``near_spot``, ``near_spot_gap``, ...)."""
        data = _legacy(data, "env.sim", "near_spot", NearSpotConfig, {"near_spot": "share", "near_spot_gap": "gap"},
                       "near_spot", "the settings of the targets beside hiding places")
        data = _legacy(data, "env.sim", "start_near", StartNearConfig,
                       {"start_near": "share", "start_near_distance": "distance", "start_near_height": "height"},
                       "start_near", "the settings of the starts near the target")
        return _legacy(data, "env.sim", "start_low", StartLowConfig, {"start_low": "share", "start_low_height": "height"},
                       "start_low", "the settings of the low starts")

    @field_validator("room")
    @classmethod
    def _room(cls, v: str) -> str:
        parse_room(v)
        return v

    # the bounds of every [min, max] interval field (the extensions' are in their sub-configs)
    _INTERVALS: ClassVar[dict[str, tuple[float, float]]] = {
        "light_intensity": (0.0, 2.0), "target_scale": (0.05, 0.5), "target_yaw_deg": (-360.0, 720.0),
    }

    @field_validator(*_INTERVALS)
    @classmethod
    def _interval(cls, v: tuple[float, float], info: ValidationInfo) -> tuple[float, float]:
        return _check_interval(info.field_name, v, *cls._INTERVALS[info.field_name])

    MAX_LAYOUT_POOL: ClassVar[int] = 64

    @model_validator(mode="after")
    def _workers(self) -> "SimConfig":
        if self.render_workers > self.n_envs:
            raise ValueError(
                f"render_workers ({self.render_workers}) must be in [1, n_envs={self.n_envs}]"
            )
        if self.layout_pool is not None:
            first, last = self.layout_pool
            if not 0 <= first <= last or last - first + 1 > self.MAX_LAYOUT_POOL:
                raise ValueError(f"layout_pool: (first, last) layout seeds with 0 <= first <= last and at most "
                                 f"{self.MAX_LAYOUT_POOL} seeds, got {self.layout_pool}")
            if self.layout_seed != 0:
                raise ValueError(f"layout_pool {self.layout_pool} and layout_seed {self.layout_seed}: set one of them")
            if self.backend != "mujoco":
                raise ValueError(f"layout_pool: the {self.backend!r} backend has one layout; use backend 'mujoco'")
            if self.render_workers > 1:
                raise ValueError("layout_pool: needs render_workers = 1 (each render worker would draw its own rooms)")
        if self.backend == "warp" and self.randomise.appearance.enabled:
            raise ValueError("randomise.appearance: the appearance randomisation needs backend 'mujoco' (not 'warp')")
        return self

    @property
    def room_size(self) -> tuple[float, float, float]:
        return parse_room(self.room)

    @property
    def decision_dt(self) -> float:
        """Seconds per policy decision (default 5 x 0.02 s = 0.1 s, 10 Hz)."""
        return self.physics_dt * self.decision_period


#: m: the edge of the coverage cubes (the episode summaries' ``coverage``) unless the coverage bonus sets its own
COVERAGE_CELL = 0.5


class CoverageConfig(_Extension):
    """An episodic coverage bonus (``RewardConfig.coverage``), an extension (absent: the paper's reward).

    The room is cut into cubes of ``cell`` m; a drone that enters a cube no drone of its team has
    entered in this episode receives ``+bonus``. (The episode summaries' ``coverage``, the cubes
    entered, counts cubes of ``cell`` m too, :data:`COVERAGE_CELL` when the bonus is absent.)
    """

    bonus: float = Field(..., **_positive(1.0))
    cell: float = Field(COVERAGE_CELL, **_range(0.1, 2.0))


class ApproachConfig(_Extension):
    """Approach shaping (``RewardConfig.approach``), an extension (absent: the paper's reward).

    Each step a drone receives ``weight`` times the metres it came nearer to the target's centre
    (negative when it moved away): the difference of the potential -weight * distance (Ng et al.
    1999 with gamma = 1), so over an episode it sums to weight * (start distance - end distance).
    It uses the target's position, which only the simulator knows: a training signal, never an
    input. ``by="team"`` pays every drone the metres the team's nearest drone gained instead (equal
    credit, as the reach reward): per drone, both drones are drawn to the same point.
    """

    weight: float = Field(..., **_positive(5.0))
    by: Literal["drone", "team"] = "drone"


class SeparationConfig(_Extension):
    """Teammate separation (``RewardConfig.separation``), an extension (absent: the paper's reward).

    Each step a drone whose nearest active teammate is nearer than ``radius`` m receives
    ``-weight * (1 - distance / radius)``: a dense warning before the crash penalty, for the
    drone-drone collisions of the hidden-target search.
    """

    weight: float = Field(..., **_positive(0.1))
    radius: float = Field(0.6, **_range(0.2, 2.0))


class RewardConfig(_Strict):
    """Reward of the paper's "Reward Function" (eq. terminalReward and r_C).

    Existential penalty R_P: ``-existential / T_max`` per decision step for each active drone
    (sums to -existential * t / T_max); terminal reward R_T: ``+reach`` to every active drone when
    any drone reaches the target (equal credit assignment), r_C on a crash:
    ``r_C = -alpha |d_T| / |d_init| - (beta / pi) arccos(<d_T, d_W> / (|d_T| |d_W|)) - crash``.

    The paper's constraints are checked on load: R_P >= -1; min R_T < R_P < max R_T (i.e.
    -crash < -existential and reach > 0); -r_C <= max R_T for a crash no farther from the target
    than the start (|d_T| <= |d_init|): alpha + beta + crash <= reach.
    """

    alpha: float = Field(1.0, gt=0.0, le=1.0, json_schema_extra={"allowed": "(0, 1]"})
    beta: float = Field(0.1, gt=0.0, le=1.0, json_schema_extra={"allowed": "(0, 1]"})
    reach: float = Field(5.0, **_range(0.1, 10.0))
    crash: float = Field(3.0, **_range(0.0, 10.0))
    existential: float = Field(1.0, **_range(0.0, 1.0))
    # extensions, not in the paper (None = off = the paper's reward): shaping terms
    coverage: CoverageConfig | None = None
    approach: ApproachConfig | None = None
    separation: SeparationConfig | None = None

    @model_validator(mode="before")
    @classmethod
    def _legacy_keys(cls, data):
        """Configs written before the extensions' sub-configs (flat ``coverage``, ``coverage_cell``, ...)."""
        data = _legacy(data, "env.reward", "coverage", CoverageConfig, {"coverage": "bonus", "coverage_cell": "cell"},
                       "coverage", "the coverage bonus's settings")
        data = _legacy(data, "env.reward", "approach", ApproachConfig, {"approach": "weight", "approach_by": "by"},
                       "approach", "the approach shaping's settings")
        return _legacy(data, "env.reward", "separation", SeparationConfig,
                       {"separation": "weight", "separation_radius": "radius"}, "separation", "the separation term's settings")

    @model_validator(mode="after")
    def _paper_constraints(self) -> "RewardConfig":
        if not self.crash > self.existential:
            raise ValueError(
                f"min R_T < R_P needs crash ({self.crash}) > existential ({self.existential}): "
                "a crash must cost more than running out of time"
            )
        if self.alpha + self.beta + self.crash > self.reach + 1e-12:
            raise ValueError(
                f"-r_C <= max R_T needs alpha + beta + crash ({self.alpha + self.beta + self.crash:g}) "
                f"<= reach ({self.reach:g})"
            )
        return self


class EnvConfig(_Strict):
    """The collaborative target search MDP (paper "Problem Formulation") over a batched world."""

    sim: SimConfig = SimConfig()
    reward: RewardConfig = RewardConfig()
    # decisions; the paper's T_max = 5000 counts Unity's 50 Hz steps with a decision every 5
    t_max: int = Field(1000, **_range(1, 100000))
    reach_distance: float = Field(0.5, **_range(0.05, 2.0))
    epsilon: float = Field(0.1, **_range(0.0, 1.0))
    observation: Literal["full", "visual"] = "full"
    teammate_obs: bool = True
    autoreset: bool = True

    @model_validator(mode="after")
    def _start_near(self) -> "EnvConfig":
        near = self.sim.start_near
        if near is not None and near.distance[0] <= self.reach_distance:
            raise ValueError(
                f"sim.start_near.distance must start beyond reach_distance ({self.reach_distance:g} m), "
                f"got {near.distance[0]:g}: the drones would start at the target"
            )
        return self

    @property
    def vector_size(self) -> int:
        """Length of the vector observation: 17 (with the nearest teammate) or 14; 0 when visual-only."""
        if self.observation == "visual":
            return 0
        return 17 if self.teammate_obs else 14


class CurriculumConfig(_Strict):
    """Task-difficulty schedule (paper "Adaptive Curriculum Embedded Multistage Learning",
    Algorithms 1 and 2, Table ACEMSL-param): ``aec`` (cumulative success rate), ``aec-sw``
    (moving success rate over a window of ``window`` episodes) or ``fixed`` (epsilon_0 always)."""

    kind: Literal["aec", "aec-sw", "fixed"] = "aec"
    epsilon0: float = Field(0.1, **_range(0.0, 1.0))
    delta: float = Field(0.1, gt=0.0, le=1.0, json_schema_extra={"allowed": "(0, 1]"})
    epsilon_min: float = Field(0.1, **_range(0.0, 1.0))
    epsilon_max: float = Field(0.9, **_range(0.0, 1.0))
    sr_high: float = Field(0.85, **_range(0.0, 1.0))
    sr_low: float = Field(0.40, **_range(0.0, 1.0))
    window: int = Field(1000, **_range(1, 1_000_000))
    shared: bool = False  # one curriculum for all environments instead of one each

    @model_validator(mode="after")
    def _order(self) -> "CurriculumConfig":
        if not self.epsilon_min <= self.epsilon_max:
            raise ValueError(f"epsilon_min ({self.epsilon_min}) must be <= epsilon_max ({self.epsilon_max})")
        if not self.sr_low <= self.sr_high:
            raise ValueError(f"sr_low ({self.sr_low}) must be <= sr_high ({self.sr_high})")
        if self.kind != "fixed" and not self.epsilon_min <= self.epsilon0 <= self.epsilon_max:
            raise ValueError(f"epsilon0 ({self.epsilon0}) must be in [epsilon_min, epsilon_max] = [{self.epsilon_min}, {self.epsilon_max}]")
        return self


class EncoderConfig(_Extension):
    """A pretrained and/or frozen image encoder (``NetworkConfig.encoder``), an extension (absent:
    the paper's CNNs, trained end to end from a fresh start). A SAC stage takes it frozen only
    (its actor and twin Q then share the one encoder; see :mod:`acemsl.algo.sac`).

    ``init``: a pretrained image encoder (a file of acemsl.train.save_encoder, e.g. from
    ``acemsl pretrain-encoder`` or scripts/probe_encoder.py --save) for the policy's and the
    critic's CNNs when a run starts from scratch; weights from init_from, an earlier stage or a
    resumed checkpoint take precedence. ``freeze``: the CNNs are not trained (PPO updates only the
    rest), keeping the weights they start with: ``init``'s, init_from's or an earlier stage's.
    """

    init: str | None = None
    freeze: bool = False

    @property
    def off(self) -> bool:
        """Neither a file nor frozen: the paper's CNNs (``NetworkConfig`` keeps None instead)."""
        return self.init is None and not self.freeze


class NetworkConfig(_Strict):
    """Paper "Network Architecture" (ML-Agents nature_cnn, 2 x 512 Swish, LSTM memory 256)."""

    hidden_units: int = Field(512, **_range(16, 4096))
    num_layers: int = Field(2, **_range(1, 8))
    memory_size: int = Field(256, **_range(8, 2048))
    use_lstm: bool = True
    shared_encoder: bool = False  # False: ML-Agents' separate critic; True: critic reuses the CNN
    normalize: bool = True
    # an extension, not in the paper ("none" = the paper's CNN): "channel" standardises each frame's
    # colour channels over its pixels before the CNN (acemsl.nn.standardise_channels), which undoes a
    # camera's exposure, white balance and brightness offset; "both": the CNN's first layer reads the frame
    # as rendered and standardised (6 channels); acemsl distill-encoder --input-norm
    input_norm: Literal["none", "channel", "both"] = "none"
    # an extension (None = off = the paper's CNNs): a pretrained and/or frozen image encoder
    encoder: EncoderConfig | None = None
    # an extension, not in the paper: an asymmetric critic (Pinto et al. 2018, "Asymmetric Actor
    # Critic for Image-Based Robot Learning"). The critic also reads where the target is in each
    # drone's camera frame (CTSVecEnv.target_label: unit direction and distance / 5 m), which the
    # simulator knows during training; the policy, and so the exported model, never sees it. A
    # critic that knows where a hidden target lies can value the approach to it before the reach
    # reward comes, so the advantages say which moves were toward it. PPO stages only (TrainConfig
    # refuses it beside a SAC stage).
    critic_target: bool = False

    @model_validator(mode="before")
    @classmethod
    def _legacy_keys(cls, data):
        """Configs written before the extensions' sub-configs (flat ``encoder_init``, ``freeze_encoder``).
        An encoder with neither ``init`` nor ``freeze`` (``--set net.encoder.freeze=false``) is None."""
        data = _legacy(data, "net", "encoder", EncoderConfig, {"encoder_init": "init", "freeze_encoder": "freeze"},
                       None, "the encoder's settings")
        enc = data.get("encoder") if isinstance(data, dict) else None
        if enc is not None:
            try:
                enc = enc if isinstance(enc, EncoderConfig) else EncoderConfig.model_validate(enc)
            except ValidationError:
                return data  # reported where it is validated, with its path
            if enc.off:
                data = {**data, "encoder": None}
        return data

    @field_validator("memory_size")
    @classmethod
    def _even(cls, v: int) -> int:
        if v % 2:
            raise ValueError(f"memory_size must be even (hidden + cell halves), got {v}")
        return v


class AuxTargetConfig(_Extension):
    """An auxiliary target-location loss (``PPOConfig.aux_target``), an extension (absent: PPO's loss).

    ``weight`` times the loss in which a linear head on the policy's LSTM output predicts where
    the target is, in the drone's camera frame (unit direction and distance / 5 m, privileged
    labels read from the simulator during training only; the exported policy does not have the
    head). Auxiliary tasks of this kind (Jaderberg et al. 2017 "UNREAL"; Lample & Chaplot 2017, who
    predict game features such as "an enemy is in view") give a dense learning signal to the image
    encoder and the memory where the reward is sparse.
    """

    weight: float = Field(..., **_positive(100.0))


class TeacherConfig(_Extension):
    """The scripted search teacher's loss during PPO (``PPOConfig.teacher``), an extension (absent:
    PPO's loss).

    ``weight`` times a behaviour-cloning loss kept during PPO (as in DAPG, Rajeswaran et al. 2018):
    the squared error between the policy's mean and the action the scripted search teacher
    (acemsl.teacher.SearchTeacher, privileged, training only) would take in each collected state.
    With ``schedule = "linear"`` the weight falls to 0 over ``max_steps``. PPO stages and local
    collection only (not with SAC, nor with --ray). The rest are the teacher's settings.
    """

    weight: float = Field(..., **_positive(100.0))
    schedule: Literal["constant", "linear"] = "constant"
    arrive: float = Field(0.35, **_range(0.05, 1.0))  # m: a goal of the teacher's route counts as reached
    voxel: float = Field(0.05, **_range(0.02, 0.5))  # m: the teacher's map grid (coarser: faster to build)
    speed: float = Field(0.6, **_range(0.1, 2.0))  # m/s: the teacher's top speed
    lookahead: int = Field(6, **_range(1, 40))  # voxels ahead on its path that the teacher steers at
    # m: the teacher steers away from a teammate nearer than this (0 = off); a faster teacher needs it
    clearance: float = Field(0.0, **_range(0.0, 2.0))
    # the teacher's route: every hiding place's reach point ("spots"), or a lawnmower through fixed
    # viewpoints `sweep_spacing` m apart, turning at `spin` of its top yaw rate ("sweep"; acemsl.teacher)
    route: Literal["spots", "sweep"] = "spots"
    sweep_spacing: float = Field(1.25, **_range(0.3, 5.0))
    spin: float = Field(0.5, **_range(0.01, 1.0))


class PPOConfig(_Strict):
    """PPO with ML-Agents semantics, Table ppo-param."""

    batch_size: int = Field(2048, **_range(16, 1_000_000))
    buffer_size: int = Field(10240, **_range(16, 10_000_000))
    learning_rate: float = Field(3e-4, gt=0.0, le=1.0, json_schema_extra={"allowed": "(0, 1]"})
    lr_schedule: Literal["linear", "constant"] = "linear"
    num_epoch: int = Field(3, **_range(1, 100))
    time_horizon: int = Field(128, **_range(1, 100_000))
    sequence_length: int = Field(64, **_range(1, 10_000))
    beta: float = Field(0.01, **_range(0.0, 1.0))
    epsilon: float = Field(0.2, **_range(0.0, 1.0))
    lambd: float = Field(0.95, **_range(0.0, 1.0))
    gamma: float = Field(0.99, **_range(0.0, 1.0))
    max_steps: int = Field(12_000_000, **_range(1, 10**12))
    # extensions, not in the paper (None = off = PPO's loss): an auxiliary target-location loss and
    # the scripted search teacher's behaviour-cloning loss
    aux_target: AuxTargetConfig | None = None
    teacher: TeacherConfig | None = None

    @model_validator(mode="before")
    @classmethod
    def _legacy_keys(cls, data):
        """Configs written before the extensions' sub-configs (flat ``aux_target``, ``teacher_bc``, ...)."""
        data = _legacy(data, "ppo", "aux_target", AuxTargetConfig, {"aux_target": "weight"}, "aux_target",
                       "the auxiliary loss's settings")
        return _legacy(data, "ppo", "teacher", TeacherConfig,
                       {"teacher_bc": "weight", "teacher_bc_schedule": "schedule", "teacher_arrive": "arrive",
                        "teacher_voxel": "voxel", "teacher_speed": "speed", "teacher_lookahead": "lookahead",
                        "teacher_clearance": "clearance"}, "teacher_bc", "the teacher's settings")

    @model_validator(mode="after")
    def _sizes(self) -> "PPOConfig":
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size ({self.batch_size}) must be <= buffer_size ({self.buffer_size})")
        if self.batch_size % self.sequence_length:
            raise ValueError(f"batch_size ({self.batch_size}) must be a multiple of sequence_length ({self.sequence_length})")
        return self


class SACTrainConfig(_Strict):
    """SAC baseline (SAC-AEC), the paper's SAC column of Table ppo-param where it gives values.

    Its departures from the table's shared rows, in one place, with the reason for each:

    * batch size 128, not 2048: the shared 2048 is PPO's minibatch of on-policy sequences; a SAC
      gradient step samples its batch from the replay (ML-Agents' SAC default, 128);
    * learning-rate schedule constant, not linear: ML-Agents' SAC default; a linear decay over the
      budget would stop an off-policy learner that keeps sampling old data;
    * number of epochs: none (SAC takes one gradient step per ``steps_per_update`` = 10 agent
      steps, the table's "Update steps");
    * network: feed-forward with 256 hidden units per layer and no LSTM (ML-Agents' SAC default
      width), its own CNNs trained end to end (the replay stores images), or with
      ``net.encoder.freeze`` (the fast path, an extension) one frozen pretrained encoder that
      actor and twin Q share (the replay stores its features); 3 million steps (the table's SAC
      budget).
    """

    learning_rate: float = Field(3e-4, gt=0.0, le=1.0, json_schema_extra={"allowed": "(0, 1]"})
    gamma: float = Field(0.99, **_range(0.0, 1.0))
    tau: float = Field(0.005, **_range(0.0, 1.0))
    batch_size: int = Field(128, **_range(1, 100_000))
    buffer_size: int = Field(1000, **_range(1, 10_000_000))
    steps_per_update: float = Field(10.0, gt=0.0, le=1000.0, json_schema_extra={"allowed": "(0, 1000]"})
    init_entcoef: float = Field(0.5, gt=0.0, le=10.0, json_schema_extra={"allowed": "(0, 10]"})
    target_entropy: float | None = None  # None: -action_dim (ML-Agents)
    warmup_steps: int = Field(256, **_range(0, 10_000_000))
    hidden_units: int = Field(256, **_range(8, 4096))
    time_horizon: int = Field(128, **_range(1, 100_000))
    max_steps: int = Field(3_000_000, **_range(1, 10**12))
    log_every: int = Field(10240, **_range(1, 10**9))  # agent steps between metric rows / checkpoints


def is_weights_file(path) -> bool:
    """A stage's ``init_from`` names a file (a checkpoint or an exported policy), not a stage."""
    return str(path).endswith((".pt", ".onnx"))


class StageConfig(_Strict):
    """One stage of a method (paper "Stage 1" / "Stage 2")."""

    name: str
    n_drones: int = Field(1, **_range(1, 8))
    # name of an earlier stage whose final weights initialise this one, or a checkpoint file
    # (``*.pt``: another run's ``final.pt`` or ``ckpt_*.pt``; ``*.onnx``: an exported policy such as a
    # shipped model, whose critic then starts fresh), e.g. stage 2 from a stage-1 run
    init_from: str | None = None
    curriculum: CurriculumConfig = CurriculumConfig()
    observation: Literal["full", "visual"] = "full"
    algo: Literal["ppo", "sac"] = "ppo"
    max_steps: int | None = Field(None, ge=1, json_schema_extra={"allowed": ">= 1"})


class TrainConfig(_Strict):
    """A training run: a method's stages under a preset (the run directory keeps it as YAML)."""

    method: str
    preset: str
    seed: int = Field(0, **_range(0, 2**31 - 1))
    env: EnvConfig = EnvConfig()
    net: NetworkConfig = NetworkConfig()
    ppo: PPOConfig = PPOConfig()
    sac: SACTrainConfig = SACTrainConfig()
    stages: list[StageConfig]
    checkpoint_every: int = Field(1, **_range(1, 10_000))  # updates between checkpoints
    keep_checkpoints: int = Field(10, **_range(1, 1000))
    device: Literal["auto", "cpu", "cuda"] = "auto"
    torch_threads: int = Field(0, **_range(0, 256))  # 0: one per core
    # torch threads while collecting: 1 avoids OpenMP and Mesa's render threads fighting for the
    # cores (measured: collection 15 % faster, small-batch inference up to 5x faster); 0 = same as updates
    collect_threads: int = Field(1, **_range(0, 256))

    @model_validator(mode="after")
    def _stages(self) -> "TrainConfig":
        names = [s.name for s in self.stages]
        if not names:
            raise ValueError("stages: a method needs at least one stage")
        if len(set(names)) != len(names):
            raise ValueError(f"stages: names must be unique, got {names}")
        for i, s in enumerate(self.stages):
            if s.init_from is not None and s.init_from not in names[:i] and not is_weights_file(s.init_from):
                raise ValueError(f"stages[{i}].init_from: {s.init_from!r} is neither an earlier stage "
                                 f"(earlier: {names[:i]}) nor a checkpoint (*.pt) or exported policy (*.onnx)")
        return self

    @model_validator(mode="after")
    def _ppo_only(self) -> "TrainConfig":
        """The extensions of PPO's network and loss are refused where a stage trains SAC."""
        sac = next((s for s in self.stages if s.algo == "sac"), None)
        if sac is None:
            return self
        if self.net.encoder is not None and not self.net.encoder.freeze:
            raise ValueError(f"net.encoder: stage {sac.name!r} trains SAC, whose actor and twin Q train CNNs of their own; "
                             "a pretrained encoder for SAC must be frozen (net.encoder.freeze=true: one shared encoder, "
                             "the replay storing its features)")
        if self.net.critic_target:
            raise ValueError(f"net.critic_target: stage {sac.name!r} trains SAC; it is for PPO stages only")
        if self.net.input_norm != "none":
            raise ValueError(f"net.input_norm: stage {sac.name!r} trains SAC, whose CNNs take the frames as rendered; "
                             "it is for PPO stages only")
        if self.ppo.teacher is not None:
            raise ValueError(f"ppo.teacher: stage {sac.name!r} trains SAC; the teacher's loss is for PPO stages only")
        return self


class RecipeConfig(_Strict):
    """A training recipe file (``acemsl train --config FILE``): what ``acemsl train``'s options say,
    in a file that can be kept beside a model (``configs/recipes/``). Options given on the command
    line as well replace the file's; ``--set`` overrides come after the file's ``overrides``."""

    method: str
    preset: str = "cpu"
    seed: int = Field(0, **_range(0, 2**31 - 1))
    overrides: list[str] = []
    stages: list[str] | None = None  # only these stages of the method
    init_from: str | None = None  # a checkpoint or exported policy that initialises the first stage run
    until: int | None = Field(None, ge=1, json_schema_extra={"allowed": ">= 1"})  # pause at this many agent steps


# ----------------------------------------------------------------------------- encoder distillation
@dataclass(frozen=True)
class DistillConfig:
    """``acemsl distill-encoder``'s settings (:mod:`acemsl.distill`)."""

    episodes: int = 64  # episodes flown by the model for the pairs
    stride: int = 2  # one pair per drone every `stride` decisions
    tdl: float = 0.5
    epochs: int = 6
    batch: int = 128
    learning_rate: float = 1e-4
    randomise: tuple = (("camera", "training"), ("appearance", "training"))  # SimConfig.randomise, as pairs
    # the camera's effects drawn afresh for every mini-batch on frames rendered with the room's
    # appearance only (False: the one draw of each frame's episode, as the randomised world gave it)
    augment: bool = True
    # the room's appearance drawn afresh for every rendered decision (False: once per episode)
    fresh_appearance: bool = True
    student_init: str = ""  # an encoder file to start the distilled CNN from (default: a copy of the policy's)
    # "channel": the distilled CNN standardises each frame's channels first; "both": it reads them as
    # rendered and standardised (NetworkConfig.input_norm)
    input_norm: str = "none"
    # the share of the randomised frames of every mini-batch seen through a random 3x3 colour-mixing
    # convolution drawn per frame (Lee et al. 2020, "Network Randomization"); 0: none
    random_conv: float = 0.0
    # the share of the randomised frames of every mini-batch blended with a random procedural pattern of
    # their own (coloured multi-scale noise, weight up to 0.5; "random overlay", Hansen and Wang 2021); 0: none
    overlay: float = 0.0
    layout_seed: int = 0
    n_envs: int = 16
    seed: int = 0

    def __post_init__(self):
        checks = {"episodes": (2, 100000), "stride": (1, 100), "tdl": (0.0, 1.0), "epochs": (1, 200),
                  "batch": (2, 4096), "learning_rate": (1e-7, 1.0), "n_envs": (1, 256)}
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ConfigError(f"distill.{name}: {v} is outside [{lo}, {hi}]")
        if self.input_norm not in ("none", "channel", "both"):
            raise ConfigError(f"distill.input_norm: expected 'none', 'channel' or 'both', got {self.input_norm!r}")
        for name in ("random_conv", "overlay"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"distill.{name}: {getattr(self, name)} is outside [0, 1]")
        if not self.randomise:
            raise ConfigError("distill.randomise: expected the randomisation to distil against (--camera or --appearance not off)")


# ----------------------------------------------------------------------------- behaviour cloning
@dataclass(frozen=True)
class CloneConfig:
    """``acemsl imitate``'s settings (:func:`acemsl.imitate.clone`, an extension); every field is
    also the command's option of the same name."""

    rounds: int = 4
    round_steps: int = 1024  # decision steps per environment and round (a multiple of seq_len)
    epochs: int = 4
    seq_len: int = 64
    batch_seqs: int = 32
    learning_rate: float = 3e-4
    tdl: float = 0.6  # TDL of the episodes (fixed: the curriculum is PPO's)
    beta0: float = 1.0  # share of teacher-flown episodes in round 0
    beta_decay: float = 0.5
    log_std_min: float = -2.0
    # Gaussian noise (env units) on the teacher's executed actions, not on its labels (DART, Laskey
    # et al. 2017): with the last action in the observation, clean teacher data teach the student
    # to repeat its last action; the noise breaks that correlation and shows it the way back
    action_noise: float = 0.15
    voxel: float = 0.05
    margin: float = 0.02  # the teacher's clearance (m, beyond the drone's collision radius)
    teacher_arrive: float = 0.15  # m: a goal of the teacher's route counts as reached where the teacher flies
    student_arrive: float = 0.35  # and where the student flies (a student passing a goal a little off goes on)
    speed: float = 0.6  # m/s: the teacher's top speed
    lookahead: int = 6  # voxels ahead on its path that the teacher steers at
    teammate_clearance: float = 0.0  # m: the teacher steers away from a nearer teammate (0 = off)
    # the teacher's route (acemsl.teacher): "spots", every hiding place's reach point; "sweep", a
    # lawnmower through fixed viewpoints, `sweep_spacing` m apart, turning at `spin` of its top yaw rate
    route: str = "spots"
    sweep_spacing: float = 1.25
    spin: float = 0.5

    def __post_init__(self):
        checks = {"rounds": (1, 100), "round_steps": (16, 100000), "epochs": (1, 100), "seq_len": (2, 1024),
                  "batch_seqs": (1, 4096), "learning_rate": (1e-6, 1.0), "tdl": (0.0, 1.0), "beta0": (0.0, 1.0),
                  "beta_decay": (0.0, 1.0), "action_noise": (0.0, 1.0), "log_std_min": (-10.0, 0.0), "voxel": (0.02, 0.5), "margin": (0.0, 0.3),
                  "teacher_arrive": (0.05, 1.0), "student_arrive": (0.05, 1.0), "speed": (0.1, 2.0),
                  "lookahead": (1, 40), "teammate_clearance": (0.0, 2.0), "sweep_spacing": (0.3, 5.0), "spin": (0.01, 1.0)}
        if self.route not in ("spots", "sweep"):
            raise ConfigError(f"imitate.route: {self.route!r} is not one of 'spots', 'sweep'")
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ConfigError(f"imitate.{name}: {v} is outside [{lo}, {hi}]")
        if self.round_steps % self.seq_len:
            raise ConfigError(f"imitate.round_steps: {self.round_steps} must be a multiple of seq_len ({self.seq_len})")



def _check_interval(name: str, v: tuple[float, float], lo: float, hi: float) -> tuple[float, float]:
    a, b = float(v[0]), float(v[1])
    if not (lo <= a <= b <= hi):
        raise ValueError(f"{name} must be an interval [min, max] with {lo} <= min <= max <= {hi}, got {v}")
    return (a, b)


M = TypeVar("M", bound=BaseModel)


def _submodel(annotation: Any) -> Any:
    """The model of a field's annotation: ``M`` itself, or ``M`` of ``M | None`` (an optional sub-config)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    models = [a for a in typing.get_args(annotation) if isinstance(a, type) and issubclass(a, BaseModel)]
    return models[0] if len(models) == 1 else annotation


def _allowed(model: type[BaseModel], loc: tuple[Any, ...]) -> str | None:
    """Walk a model class along an error location and return the field's allowed range."""
    cls: Any = model
    info = None
    for part in loc:
        cls = _submodel(cls)
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)) or part not in cls.model_fields:
            return None
        info = cls.model_fields[part]
        cls = info.annotation
    if info is None:
        return None
    extra = info.json_schema_extra
    if isinstance(extra, dict) and "allowed" in extra:
        return str(extra["allowed"])
    if hasattr(info.annotation, "__args__") and getattr(info.annotation, "__origin__", None) is Literal:
        return "one of " + ", ".join(repr(a) for a in info.annotation.__args__)
    return None


def format_validation_error(model: type[BaseModel], err: ValidationError, prefix: str = "") -> str:
    lines = []
    for e in err.errors():
        loc = tuple(e["loc"])
        path = prefix + ".".join(str(p) for p in loc)
        msg = e["msg"].removeprefix("Value error, ")
        allowed = _allowed(model, loc)
        given = e.get("input")
        # a model's own check that names its field itself (legacy keys: "ppo.teacher_speed: ...")
        where = path.rstrip(".")
        text = msg if not where or msg.startswith(where + ".") else f"{where}: {msg}"
        if allowed and "allowed" not in text:
            text += f" (allowed: {allowed})"
        if e["type"] != "extra_forbidden" and not isinstance(given, dict):
            text += f"; got {given!r}"
        if e["type"] == "extra_forbidden":
            known = ", ".join(_known_fields(model, loc[:-1]))
            text = f"{path}: unknown field (known fields: {known})"
        lines.append(text)
    return "invalid configuration:\n  " + "\n  ".join(lines)


def _known_fields(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    cls: Any = model
    for part in loc:
        cls = _submodel(cls)
        if isinstance(cls, type) and issubclass(cls, BaseModel) and part in cls.model_fields:
            cls = cls.model_fields[part].annotation
    cls = _submodel(cls)
    if isinstance(cls, type) and issubclass(cls, BaseModel):
        return list(cls.model_fields)
    return []


def validate(model: type[M], data: dict[str, Any] | None = None, prefix: str = "", **overrides: Any) -> M:
    """Build ``model`` from a mapping (plus keyword overrides), raising :class:`ConfigError`."""
    payload = dict(data or {})
    payload.update(overrides)
    try:
        return model.model_validate(payload)
    except ValidationError as err:
        raise ConfigError(format_validation_error(model, err, prefix)) from None


def load_config(path: str | Path, model: type[M] = SimConfig) -> M:  # type: ignore[assignment]
    """Load a YAML file into ``model``; errors name the file and the field."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f"{path}: cannot read YAML: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        return validate(model, data)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None
