"""Typed config schemas: one dataclass per config group (and per typed node of a command's config).

Each dataclass is registered with Hydra's ConfigStore as `schema/<name>`, and the YAML files name
it first in their defaults list (Hydra's "structured config schema" pattern):

    # conf/grasp/default.yaml                 # conf/train.yaml
    defaults:                                 defaults:
      - /schema/grasp@_here_                    - /schema/train@train
      - _self_                                  - ...

so a misspelt key or a value of the wrong type, in a YAML file or an override, fails at composition
with Hydra's own error (`Could not override 'grasp.frction'`, `Value 'abc' of type 'str' could not
be converted to Integer`). The YAML files keep their values and comments; the dataclass defaults
are the same values (tests/test_schemas.py checks that they agree) and are the only defaults the
code knows: library code gets a partial mapping (or None) as a typed object with `settings(cls,
cfg)`. Table-like keys (a hand's joint map and fingers, the label rules, a dataset's splits) have
no dataclass default: their home is the YAML file.

`settings` keeps the rule of the `_get(cfg, key, default)` helpers it replaces: a key that is absent,
or None where the field does not allow None, takes the schema's default; unknown keys are ignored
(configs stored in checkpoints, manifests and run.json files of older runs still load).

This module imports nothing heavy and nothing of fingan but `fingan.paths` (the package registers
the schemas on import, before any composition); checks that need other packages' tables live with
those packages (`fingan.report.build.check_options` for `ReportOptions`).
"""

import copy
import dataclasses
import functools
import json
import math
from dataclasses import dataclass, field
from collections.abc import Mapping
from typing import Any, Dict, List, Optional, TypeVar

from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from hydra.initialize import get_gh_backup, restore_gh_from_backup
from omegaconf import MISSING, DictConfig, ListConfig, OmegaConf

from .paths import CONF_DIR, display_path

T = TypeVar("T")


# ============================================================================================
# objects: conf/dataset/*.yaml


@dataclass(unsafe_hash=True)
class SDFSettings:
    """Grid settings (all lengths in metres). They are part of the cache key.

    pitch: node spacing; resolution: nodes along the longest padded side (overrides pitch when
    set); margin: padding around the mesh's bounding box (hands approach from a distance);
    max_nodes: the pitch grows until the grid has at most this many nodes; band: width of the
    exact-distance band in voxels; smooth_gradient: Gaussian sigma (voxels) applied to the
    gradient channels, 0 = plain central differences.
    """

    pitch: float = 0.002
    resolution: Optional[int] = None
    margin: float = 0.04
    max_nodes: int = 4_000_000
    band: float = 1.5
    smooth_gradient: float = 0.0

    @classmethod
    def from_cfg(cls, cfg: Any | None) -> "SDFSettings":
        """From a mapping / DictConfig with any subset of the fields (others: defaults)."""
        return settings(cls, cfg)

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class DatasetConfig:
    """`dataset=...`: the keys every loader has (conf/dataset/_common.yaml holds their values)."""

    name: str = MISSING
    loader: str = MISSING  # ycb | egad | random_urdfs | primitives | union
    root: Optional[str] = None  # the data folder (fingan.paths.resolve); unused by primitives
    units: str = "auto"  # m | mm | auto
    scale: float = 1.0
    min_extent: float = 0.005  # m (= fingan.objects.mesh.DEFAULT_EXTENT_RANGE)
    max_extent: float = 1.0
    select: Any = None  # null | a name pattern | a list of them
    max_objects: Optional[int] = None
    n_jobs: int = 1
    surface_samples: int = 2048
    sample_seed: int = 0
    remesh_pitch: float = 0.002
    allow_remesh: bool = True
    cache: bool = True
    cache_dir: Optional[str] = None
    sdf: SDFSettings = field(default_factory=SDFSettings)
    splits: Dict[str, Any] = field(default_factory=dict)  # split -> pattern list (or one pattern)
    # Mass (kg) of an object: its entry in `masses` (measured masses, e.g. YCB's published table), else
    # density (kg/m^3) x mesh volume. Household objects are hollow, so a solid density overestimates them.
    masses: Dict[str, float] = field(default_factory=dict)
    density: float = 500.0


@dataclass
class PrimitivesDatasetConfig(DatasetConfig):
    """`dataset=primitives`: a procedural set (fingan.objects.primitives)."""

    # kind -> count; null = 4 of each kind. (A dict default would merge with the YAML's, not be replaced.)
    counts: Optional[Dict[str, int]] = None
    size_range: List[float] = field(default_factory=lambda: [0.04, 0.12])
    generator_seed: int = 0


@dataclass
class UnionDatasetConfig(DatasetConfig):
    """`loader: union` (e.g. conf/dataset/ycb_random_urdfs.yaml): the objects of several datasets as
    one. `parts` maps a part's name to its own dataset config (loader, root, splits, max_objects,
    masses: each part keeps its own); a split of the union is that split of every part, in `parts`
    order; the union's `max_objects` caps the total. Object names must be unique across the parts."""

    parts: Dict[str, Any] = field(default_factory=dict)


def dataset_settings(cfg: Any) -> DatasetConfig:
    """`cfg.dataset` (or a mapping) as its typed schema (primitives and union have their own)."""
    plain = dict(_plain(cfg) or {})
    plain["loader"] = plain.get("loader") or plain.get("name") or "random_urdfs"  # each defaults to the other
    plain["name"] = plain.get("name") or plain["loader"]
    schema = {"primitives": PrimitivesDatasetConfig, "union": UnionDatasetConfig}.get(
        plain["loader"], DatasetConfig
    )
    return settings(schema, plain)


# ============================================================================================
# hand: conf/hand/*.yaml


@dataclass
class FingerConfig:
    name: str = MISSING
    proximal_q: int = MISSING
    distal_q: int = MISSING
    knuckle: Optional[str] = None
    proximal: str = MISSING
    distal: str = MISSING


@dataclass
class HandConfig:
    """`hand=...` (conf/hand/bh280.yaml documents every key)."""

    name: str = "bh280"
    urdf: Optional[str] = None
    base_link: str = "bh_palm"
    joint_names: List[str] = MISSING
    joint_lower: List[float] = MISSING
    joint_upper: List[float] = MISSING
    joint_map: List[List[Any]] = MISSING  # [urdf joint, q index, multiplier(, offset)]
    links: Optional[List[str]] = MISSING  # null = every URDF link with geometry
    fingers: List[FingerConfig] = MISSING
    solid_source: str = "collision"
    surface_source: Optional[str] = "collision"  # None = solid_source
    n_surface_points: int = 2048
    surface_chunk: int = 16
    n_interior_points: int = 3000
    seed: int = 0
    palm_center: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0795])
    approach: List[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    fingertip: Optional[List[float]] = None
    virtual_contacts: Dict[str, List[List[float]]] = field(default_factory=dict)


# ============================================================================================
# grasp analysis: conf/grasp/default.yaml


@dataclass
class CloseConfig:
    stop_distance: float = 0.0
    distal_coupling: float = 0.344
    steps: int = 32
    bisect: int = 7
    sample_spacing: float = 0.005


RANK_BY = ("epsilon", "legacy_epsilon", "execution")  # fingan.results.ranking_score


@dataclass
class RankingLimits:
    """`ranking=...` (conf/ranking/*.yaml): the execution ranking's admissibility rule
    (`fingan.results`, rank_by=execution): the paper's real-robot rule, "the first reachable grasp
    with lowest intersection and highest quality", with the intersection made a hard limit."""

    max_penetration_mm: float = 2.0  # deeper hand-object overlap (penetration_depth_mm) is not executable
    force_limit: bool = False  # also require required_force_n <= max_force_n
    # N of total normal force the BH8-280 can squeeze with: about 15 N per fingertip (Barrett's
    # datasheet, active force at the tip) x 3 fingers.
    max_force_n: float = 45.0

    def __post_init__(self) -> None:
        if not (self.max_penetration_mm >= 0):
            raise ValueError(f"ranking.max_penetration_mm={self.max_penetration_mm}: use a depth >= 0 mm")
        if not (self.max_force_n > 0):
            raise ValueError(f"ranking.max_force_n={self.max_force_n}: use a force > 0 N")


@dataclass
class GraspConfig:
    friction: float = 0.5
    cone_edges: int = 8
    torque_radius: Optional[float] = None
    contact_tolerance: float = 0.002
    # m: samples deeper than this inside the object are penetration, not contacts (None: all count).
    # 2 mm = RankingLimits.max_penetration_mm: a grasp admissible to the execution ranking has no
    # sample that deep, so only inadmissible (deeper) grasps lose contacts.
    contact_band_in: Optional[float] = 0.002
    cluster_radius: float = 0.01
    max_contacts_per_link: int = 2
    quality_n_jobs: Optional[int] = None
    volume_for: str = "none"
    close: CloseConfig = field(default_factory=CloseConfig)


# ============================================================================================
# the annealing planner: conf/baseline/annealing.yaml (package fingan.baseline)


@dataclass
class MaxJumpConfig:
    translation: float = 0.1
    rotation: float = 0.785398
    eigengrasp_fraction: float = 0.25
    joint_fraction: float = 0.5


@dataclass
class InitConfig:
    standoff: float = 0.05
    posture: str = "origin"


@dataclass
class UniqueConfig:
    translation: float = 0.01
    rotation: float = 0.2
    joints: float = 0.2


@dataclass
class HandContactsEnergyConfig:
    normal_weight: float = 50.0


@dataclass
class PotentialQualityEnergyConfig:
    friction: float = 1.0
    max_distance: float = 0.05
    min_cos: float = 0.7
    active_factor: float = 0.25
    min_contacts: int = 3
    cone_edges: int = 8
    wrench_space: str = "force"
    backend: str = "planner"


@dataclass
class CollisionConfig:
    points: str = "surface"
    max_points: Optional[int] = None
    sdf_backend: Optional[str] = None
    tolerance: float = 0.002
    energy: float = 1000.0
    depth_weight: float = 10.0


@dataclass
class BaselineConfig:
    """`baseline=annealing`: the GraspIt!-style planner (fingan.baseline.plan_grasps)."""

    name: str = "annealing"
    t0: float = 1.0e6
    k0: int = 30000
    steps: int = 75000
    count_from_k0: bool = True
    compress_schedule: bool = True
    dim: int = 8
    yc: float = 7.0
    hc: float = 7.0
    err_adj: float = 1.0e-6
    nbr_adj: float = 1.0
    neighbour_t0: Optional[float] = None
    n_chains: int = 64
    torch_threads: Optional[int] = 1
    search: str = "eigengrasp"
    energy: str = "potential_quality"
    max_jump: MaxJumpConfig = field(default_factory=MaxJumpConfig)
    translation_margin: float = 0.25
    resample_rounds: int = 10
    init: InitConfig = field(default_factory=InitConfig)
    keep_best: int = 360
    unique: UniqueConfig = field(default_factory=UniqueConfig)
    hand_contacts: HandContactsEnergyConfig = field(default_factory=HandContactsEnergyConfig)
    potential_quality: PotentialQualityEnergyConfig = field(default_factory=PotentialQualityEnergyConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)


# ============================================================================================
# rendering and labels: conf/render/default.yaml, conf/labels/default.yaml


@dataclass
class LightSettings:
    """TinyRenderer's single directional light (`render.light`; fingan.render.LightConfig). `follow_camera`
    puts it at the camera (a head-light, so every view is lit); otherwise `direction` (world, towards
    the light) is used."""

    follow_camera: bool = True
    direction: List[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    color: List[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    distance: float = 2.0
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05
    shadow: bool = False


@dataclass
class RenderConfig:
    width: int = 256
    height: int = 256
    n_views: int = 100
    fov_deg: float = 45.0
    near: float = 0.01
    far: float = 10.0
    distance: Optional[float] = None
    fill: float = 0.85
    color: List[float] = field(default_factory=lambda: [0.75, 0.75, 0.75])
    light: LightSettings = field(default_factory=LightSettings)


# ============================================================================================
# perception (one RGB-D view -> segmented, completed object): conf/camera/*.yaml, conf/complete.yaml


@dataclass
class DepthNoiseConfig:
    """`camera.noise`: the depth sensor's errors (fingan.perception.noise). model none | stereo."""

    model: str = "stereo"
    baseline: float = 0.050  # m, stereo baseline
    subpixel: float = 0.08  # px RMS disparity error; axial sigma = z^2 subpixel / (f_px baseline)
    grazing_deg: float = 80.0  # pixels seen more obliquely than this (ray vs surface normal) drop out
    edge_jump: float = 0.01  # m: a depth step this large to a neighbour marks an edge pixel
    edge_dropout: float = 0.5  # probability that an edge pixel drops out


@dataclass
class CameraConfig:
    """`camera=...`: the RGB-D camera of the perception scene (pinhole, square pixels)."""

    name: str = "d435"
    width: int = 848
    height: int = 480
    fov_deg: float = 58.0  # vertical field of view, degrees
    near: float = 0.1  # clip planes, m
    far: float = 10.0
    distance: float = 0.5  # m, camera to the object's centre
    elevation_deg: float = 45.0  # above the table plane
    azimuth_deg: Optional[float] = None  # about the table normal; None: drawn from the scene seed
    noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)


@dataclass
class TableSceneConfig:
    """`perception.scene`: the table, the drop and the settling (fingan.perception.scene)."""

    table_size: List[float] = field(default_factory=lambda: [1.0, 1.0])  # m, x and y
    table_thickness: float = 0.04  # m
    table_height: float = 0.75  # m, table top above the floor
    table_color: List[float] = field(default_factory=lambda: [0.55, 0.42, 0.3])
    object_color: List[float] = field(default_factory=lambda: [0.8, 0.8, 0.75])
    floor: bool = True  # pybullet_data's plane.urdf under the table
    drop_height: float = 0.02  # m, lowest point above the table top at release
    settle_s: float = 4.0  # s of simulated time at most
    time_step: float = 0.004166666666666667  # s (1/240)
    friction: float = 0.8
    rest_speed: float = 0.002  # m/s (and rad/s x object radius): at rest below this for 0.1 s
    density: float = 500.0  # kg/m^3, for the drop only
    # m, Bullet's default. Set on every scene: Bullet keeps this one value per process, and a grasp
    # simulated in the same process (fingan.pick) sets its own, which changed the next scene's settling
    contact_breaking_threshold: float = 0.02


@dataclass
class SegmentConfig:
    """`perception.segment`: table plane by RANSAC, background removal, the largest DBSCAN cluster."""

    max_range: float = 1.5  # m from the camera: farther points are background
    ransac_iterations: int = 256
    ransac_threshold: float = 0.005  # m, inlier distance to the plane
    ransac_sample: int = 4096  # points scored per hypothesis
    above_table: float = 0.006  # m: points closer to the plane than this (or below it) are removed
    dbscan_eps: float = 0.012  # m
    dbscan_min_samples: int = 8
    max_points: int = 40000  # cluster at most this many points (a seeded subsample, then labels spread back)


@dataclass
class CompletionConfig:
    """`perception.completion`: the camera-aligned voxel grid and the baselines (fingan.perception.completion)."""

    methods: List[str] = field(default_factory=lambda: ["none", "mirror"])
    resolution: int = 40  # voxels per side (Varley et al. 2017)
    grid_scale: float = 1.3  # cube side = grid_scale x the cloud's largest extent across the image
    min_side: float = 0.06  # m, cube side bounds
    max_side: float = 0.4
    depth_tolerance: float = 0.003  # m: a voxel this far in front of the observed surface is still seen
    mirror_angles: int = 36  # orientations of the vertical symmetry plane searched over 180 degrees
    mirror_offsets: int = 9  # plane positions along its normal, within +-0.25 cube sides of the centroid
    mirror_points: int = 3000  # cloud points scored per candidate plane
    mirror_distance_weight: float = 0.02  # weight of the mirrored points' mean distance (in cube sides)
    smooth: float = 0.7  # Gaussian sigma (voxels) on the occupancy before extracting the surface
    build: bool = True  # fingan.objects.build_object on each completed mesh (SDF, samples, centre)
    checkpoint: Optional[str] = None  # the `cnn` completer's checkpoint (.pt or a run folder)
    cnn_threshold: float = 0.5  # `cnn`: occupied where the predicted probability exceeds this
    # the extracted surface moved along its normals by this many voxels (< 0: inward). Occupied voxels
    # reach half a voxel past the points that occupy them, so the surface sits that far outside
    surface_offset_voxels: float = 0.0


@dataclass
class ShapeMetricsConfig:
    """`perception.metrics`: completed shape vs the true mesh."""

    iou_resolution: int = 64  # inside tests along the longest side of the two meshes' joint box
    chamfer_samples: int = 5000  # surface samples per mesh
    seed: int = 0


@dataclass
class CompletionNetConfig:
    """`complete.net`: the 3D CNN of the `cnn` completer (fingan.perception.cnn.CompletionNet)."""

    channels: int = 8  # feature channels of the first stage; doubled at each of the 3 downsamplings
    bottleneck: int = 128  # width of the fully connected code at 5^3 (global shape context)


@dataclass
class CompletionTrainConfig:
    """`complete`: training the `cnn` completer in `python -m fingan.complete` (fingan.perception.cnn)."""

    train: bool = False  # train (or resume) before evaluating; the checkpoint then feeds `cnn`
    resume: bool = True  # continue from <output_dir>/checkpoints/last.pt when it exists
    datasets: List[str] = field(default_factory=lambda: ["random_urdfs", "ycb"])  # keys of train_data
    split: str = "train"  # the split of each training dataset
    views: int = 8  # seeded views (scenes) per training object
    seed: int = 100000  # training scene seeds: seed + views x object index + view
    n_jobs: int = 1  # joblib processes over objects for the training samples
    epochs: int = 30
    batch_size: int = 16
    lr: float = 0.001  # Adam
    weight_decay: float = 0.0
    pos_weight: Optional[float] = None  # BCE weight of occupied voxels; None: empty / occupied ratio
    flip: bool = True  # augment by mirroring camera x (the image's left-right), a symmetry of the view
    checkpoint_every: int = 5  # epochs
    threads: Optional[int] = None  # torch threads for training; None: torch's default
    net: CompletionNetConfig = field(default_factory=CompletionNetConfig)


@dataclass
class PerceptionConfig:
    """The `perception:` node of conf/complete.yaml."""

    scene: TableSceneConfig = field(default_factory=TableSceneConfig)
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    completion: CompletionConfig = field(default_factory=CompletionConfig)
    metrics: ShapeMetricsConfig = field(default_factory=ShapeMetricsConfig)


@dataclass
class ReachConfig:
    """`pick.reach`: which grasps a robot at the table could execute (fingan.evaluation.reachability)."""

    # m: every hand surface sample stays this far above the table top (2 mm picked 42 of 60 training
    # objects, 5 mm 40: within the run-to-run spread of the pick test, so 5 mm stays)
    table_clearance: float = 0.005
    pregrasp_distance: float = 0.1  # m: the open hand backed off along -approach must clear the table too
    closing_steps: int = 4  # hand configurations checked between the open and the closed fingers
    workspace: str = "camera"  # camera: the palm on the camera's side of the object (the robot's); any
    min_alignment: float = 0.0  # camera: cos of the angle between palm direction and camera, horizontal
    sample_in_workspace: bool = True  # both methods start their search from approaches in the workspace
    sample_max_tilt_deg: float = 30.0  # those approaches: at most this far from straight down
    # each grasp fitted above the table (fit_above_table): the hand slid back along -approach by each
    # distance (m), the fingers opened and closed against the object and the table; [] = as sampled
    fit_backoffs: List[float] = field(
        default_factory=lambda: [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1]
    )


@dataclass
class PickConfig:
    """`pick`: the paper's real-robot test in simulation (`python -m fingan.pick`, fingan.evaluation.pick)."""

    methods: List[str] = field(default_factory=lambda: ["multifingan", "annealing"])
    # shape each method plans on: a completion method (fingan.perception.COMPLETERS) or "true_mesh" (the
    # true mesh placed as settled: the cost of perception is the difference)
    shapes: List[str] = field(default_factory=lambda: ["cnn", "true_mesh"])
    grasps: int = 20  # per object and method (the paper: 20); the planner keeps its best `grasps`
    rank_by: str = "execution"  # the ranking among reachable grasps (fingan.results.RANK_BY)
    reach: ReachConfig = field(default_factory=ReachConfig)
    simulate: bool = True  # execute the chosen grasp on the true object (sim config group)
    # how the robot executes it: "guarded" (a guarded move: the open hand goes from the pre-grasp along
    # the approach and stops at its first contact with the true object or at the plan; each finger goes
    # from open toward the planned closure and stops before its first contact) or "planned" (the
    # physics protocol's own start: the scored pose and joints)
    execution: str = "guarded"
    resume: bool = True  # reuse finished objects in <run>/objects/ when the config is the same
    figures: int = 6  # objects drawn in figure1.png (input image, completed shape, chosen grasp)


@dataclass
class LabelsConfig:
    spread_bands: Dict[str, List[float]] = MISSING
    wrap_width: List[float] = field(default_factory=lambda: [0.045, 0.085])
    min_fingers_wrap: int = 2
    rules: Dict[str, Dict[str, Any]] = MISSING
    preshapes: Dict[str, Dict[str, float]] = MISSING


# ============================================================================================
# Multi-FinGAN: conf/model/, conf/encoder/, conf/loss/, conf/train.yaml's train / refine / val


@dataclass
class ClassifierConfig:
    num_classes: int = 7  # len(fingan.model.GRASP_CLASSES)
    hidden: List[int] = field(default_factory=list)
    dropout: float = 0.0
    threshold: float = 0.5
    class_choice: str = "random"


@dataclass
class DeltaScaleConfig:
    q: float = 1.0
    t: float = 0.1
    r: float = 1.0


@dataclass
class GeneratorConfig:
    feature_proj: int = 128
    hidden: int = 512
    n_blocks: int = 2
    dropout: float = 0.0
    rot_input: str = "axis_angle"
    rot_update: str = "add"
    joint_residual: str = "all"
    t_scale: float = 0.1
    delta_scale: DeltaScaleConfig = field(default_factory=DeltaScaleConfig)
    out_init_scale: float = 1.0e-3


@dataclass
class R0Config:
    train_sigma: float = 0.2


@dataclass
class CriticConfig:
    hidden: List[int] = field(default_factory=lambda: [48, 32, 16])
    layer_norm: bool = True
    joints: str = "all"
    rotation: str = "axis_angle"
    t_scale: float = 0.1
    condition_on_image: bool = False
    context_proj: int = 32


@dataclass
class ModelConfig:
    name: str = "multifingan"
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    r0: R0Config = field(default_factory=R0Config)
    critic: CriticConfig = field(default_factory=CriticConfig)


@dataclass
class SmallEncoderConfig:
    name: str = "small"
    resolution: int = 96
    channels: List[int] = field(default_factory=lambda: [16, 32, 64, 128])
    out_dim: int = 128
    head: str = "flatten"
    dropout: float = 0.0
    use_depth: bool = True
    depth_scale: float = 0.1
    depth_clip: float = 1.0
    depth_background: float = 1.0
    mask_background: bool = True
    channels_last: bool = True


@dataclass
class ResNet50EncoderConfig:
    name: str = "resnet50"
    weights: Optional[str] = None
    freeze: bool = False
    trainable_layers: int = 5
    resolution: int = 256
    mask_background: bool = False
    channels_last: bool = True


ENCODERS = {"small": SmallEncoderConfig, "resnet50": ResNet50EncoderConfig}


def encoder_settings(cfg: Any) -> SmallEncoderConfig | ResNet50EncoderConfig:
    """`cfg.encoder` as its typed schema (by `name`, default small); an unknown name is a ValueError."""
    plain = _plain(cfg) or {}
    name = str(plain.get("name") or "small")
    if name not in ENCODERS:
        raise ValueError(f"unknown encoder.name {name!r}; choose encoder=resnet50 or encoder=small")
    return settings(ENCODERS[name], plain)


@dataclass
class LossConfig:
    variant: str = "none"
    w_class: float = 1.0
    w_disc: float = 1.0
    w_gp: float = 10.0
    w_cont: float = 100.0
    w_int: float = 100.0
    w_orient: float = 1.0
    contact_threshold: float = 0.005
    contact_fraction: float = 0.08
    int_form: str = "area"  # area (the paper) | barrier (squared hinge on depth) | both
    int_barrier_depth: float = 0.002  # m: d0 of the barrier D^2 / d0 (D: soft-max penetration depth)
    cont_form: str = "mean"  # mean (the paper's L1 over V_cont) | softmin (per finger and class)
    cont_tau: float = 0.002  # m: soft-min temperature
    cont_band_in: float = 0.002  # m: softmin: deeper than this inside counts as a gap
    cont_tolerance: float = 0.002  # m: softmin: the palm's band reaches this far out (fingers: refine.t_d)
    w_nearest: float = (
        0.0  # L_nearest: uniform-r0 rows regressed to the nearest label grasp (0: off, the paper)
    )


@dataclass
class TrainConfig:
    """conf/train.yaml's `train:` (the optimisation)."""

    epochs: int = 800
    lr_decay_epochs: int = 400
    lr: float = 1.0e-4
    lr_critic: Optional[float] = None
    betas: List[float] = field(default_factory=lambda: [0.5, 0.999])
    batch_size: int = 100
    n_critic: int = 5
    max_steps_per_epoch: Optional[int] = None
    epochs_per_run: Optional[int] = None
    checkpoint_every: int = 10
    critic_real_q: str = "refined"
    t_init: Any = "approach"  # initial translation: approach | center | first_contact | a standoff in metres
    uniform_r0_fraction: float = 0.0  # rows per batch with a uniform r0 (geometric losses only)
    device: str = "cpu"
    threads: Optional[int] = None


@dataclass
class RefineConfig:
    """The finger refinement layer (fingan.model.refinement): `refine:` of conf/train.yaml."""

    offset: float = 0.005
    t_d: float = 0.010
    steps: int = 16
    bisect: int = 5
    sample_spacing: float = 0.005
    start: str = "open"
    palm: str = "keep"  # keep (the paper) | retreat: at test time, a palm inside the object backs out to first contact
    # | contact: every open hand moves along its approach to first contact (GraspIt's approach to contact)
    approach_travel: float = 0.1  # m: the furthest refine.palm=contact moves a clear hand forward


@dataclass
class RefineOverrides:
    """`refine:` of conf/sample.yaml and conf/evaluate.yaml: single-key overrides of the checkpoint's
    refinement settings (null = the checkpoint's value)."""

    offset: Optional[float] = None
    t_d: Optional[float] = None
    steps: Optional[int] = None
    bisect: Optional[int] = None
    sample_spacing: Optional[float] = None
    start: Optional[str] = None
    palm: Optional[str] = None
    approach_travel: Optional[float] = None


@dataclass
class ValConfig:
    every: int = 10
    at_start: bool = True
    n_views: int = 8
    grasps_per_view: int = 20
    top_k: int = 10
    select: str = "last"  # last | execution (checkpoints/best.pt by the execution-ranked top-k epsilon)


@dataclass
class DataConfig:
    """conf/train.yaml's `data:` (the generated dataset trained on, fingan.data.GraspDataset)."""

    root: Optional[str] = None  # null = the newest <cache>/datasets/<dataset.name>-* folder
    config_hash: Optional[str] = None  # with root null: the cache folder with this hash
    split: str = "train"
    val_views: Optional[int] = None  # null = the manifest's (its generation config's val_views)
    max_objects: Optional[int] = None


# ============================================================================================
# dataset generation: conf/generate.yaml's `generate:`


@dataclass
class GenerateConfig:
    """`generate:` (fingan.data.generation); n_jobs, progress and cache_dir are not in the content hash."""

    splits: List[str] = field(default_factory=lambda: ["train", "unseen"])
    max_objects: Any = None  # null | int | {split: int} (null: the dataset's max_objects)
    classes: Optional[List[str]] = None  # null: all of GRASP_CLASSES
    spread: str = "band"  # band | free
    jitter: float = 0.01  # m
    min_epsilon: float = 0.0
    max_interpenetration_cm3: float = 1.0
    max_grasps_per_class: Optional[int] = 50  # null: every passing grasp
    eval_batch: int = 128
    # the planner's candidates before closing, as refine.palm: keep (the paper) | retreat | contact
    palm: str = "keep"
    approach_travel: float = 0.1  # m: palm=contact moves a clear hand forward at most this far
    val_views: int = 10
    n_jobs: int = 1
    progress: bool = True
    cache_dir: Optional[str] = None  # null = fingan.paths.cache_dir()/datasets
    # "i/n": build only every n-th planned object from the i-th (Hydra multirun over i, e.g. through
    # the submitit launcher); the shards share the dataset folder and its manifest (locked merges)
    shard: Optional[str] = None


# ============================================================================================
# evaluation: conf/method/*.yaml, conf/eval/default.yaml


@dataclass
class MultiFinGANMethodConfig:
    name: str = "multifingan"
    class_choice: Optional[str] = None
    render_from: str = "checkpoint"
    render: Dict[str, Any] = field(default_factory=dict)


@dataclass
class AnnealingMethodConfig:
    name: str = "annealing"


@dataclass
class HeuristicMethodConfig:
    """conf/method/heuristic.yaml: approach to first contact (fingan.evaluation.heuristic)."""

    name: str = "heuristic"
    class_joints: Optional[str] = None  # None: labels.preshapes; a generated dataset: its class means
    backoff: Optional[float] = None  # m back from first contact; None: grasp.contact_tolerance
    margin: float = 0.01
    min_step: float = 5.0e-4
    max_steps: int = 400
    safety: float = 0.9
    precision: float = 1.0e-5
    labels: Any = None  # the labels group (conf/labels/), composed by the YAML's defaults


@dataclass
class UntrainedMethodConfig:
    """conf/method/untrained.yaml: a freshly initialised Multi-FinGAN (no checkpoint)."""

    name: str = "untrained"
    class_joints: Optional[str] = None
    class_choice: Optional[str] = None
    t_init: Any = "approach"
    render: Dict[str, Any] = field(default_factory=dict)
    model: Any = None  # the model and encoder groups, composed by the YAML's defaults
    encoder: Any = None
    labels: Any = None


@dataclass
class EvalConfig:
    split: str = "all"
    objects: Optional[List[str]] = None
    max_objects: Any = None  # null | int | {split: int}
    n_views: int = 5
    grasps_per_view: int = 110
    view_seed: int = 7919
    top_k: int = 10
    rank_by: str = "epsilon"  # epsilon | legacy_epsilon | execution (fingan.results; limits: `ranking`)
    eval_batch: int = 128
    threads: Optional[int] = None
    resume: bool = True

    def __post_init__(self) -> None:
        if self.rank_by not in RANK_BY:
            raise ValueError(f"eval.rank_by={self.rank_by!r}: use one of {', '.join(RANK_BY)}")


# ============================================================================================
# physics check: conf/sim/*.yaml (fingan.sim.settings re-exports these)

SIM_PROTOCOLS = ("lift_rotate", "disturbance")
SIM_ENGINES = ("pybullet", "mujoco")


@dataclass
class HandDrive:
    """How the simulated BH8-280 is driven (`fingan.sim.protocols`, contact-latched closing).

    Torques: Barrett's BH8-280 datasheet rates the hand at about 15 N of active fingertip force per
    finger (20 N passive) and a 2 kg payload. The fingertip sits ~0.12 m from the proximal joint
    (link 0.070 m + tip 0.058 m, bent): 15 N x 0.12 m = 1.8 N m; ~0.05 m from the distal joint:
    15 N x 0.05 m = 0.75 N m. Those are the squeeze torques. A latched joint holds its angle through
    the worm gear (not back-drivable): a holding torque well above any squeeze (`hold_force`).
    `coupling`: the TorqueSwitch ratio (distal 0.84 / proximal 2.44) while the proximal still moves.
    """

    proximal_force: float = 1.8  # N m, squeeze torque of a proximal joint (15 N at ~0.12 m)
    distal_force: float = 0.75  # N m, squeeze torque of a distal joint (15 N at ~0.05 m)
    hold_force: float = 20.0  # N m, worm-gear holding torque of a latched joint (and the spread)
    close_velocity: float = 1.5  # rad/s, proximal closing speed (the real hand: ~1 s for 140 deg)
    distal_velocity: float = 1.5  # rad/s, distal speed once its proximal has latched
    coupling: float = 0.344  # distal speed = coupling x proximal speed until the proximal latches
    base_max_force: float = 2000.0  # N, the stiff constraint that carries the palm along its path
    lateral_friction: float = 1.0  # the hand's own coefficient; Bullet multiplies both bodies' values


@dataclass
class Disturbance:
    """DexGraspBench's six-direction test: with gravity off, push the held object with
    `force_scale` x m g along each of +-x, +-y, +-z of the object frame for `duration` s, each
    direction from the same squeezed grasp (save/restore). A direction is resisted when the object's
    pose in the palm frame stays within 5 cm / 15 deg (DexGraspBench's thresholds); the grasp
    succeeds when all six are."""

    force_scale: float = 1.0  # k: the push is k x m g
    duration: float = 0.3  # s per direction (unresisted, 1 g moves an object 44 cm in 0.3 s)
    max_translation: float = 0.05  # m
    max_rotation: float = 0.2617993877991494  # rad (15 deg)


COLLISION_FALLBACKS = ("coacd_coarse", "vhacd", "hull")  # sim.collision_fallback entries


@dataclass
class SimSettings:
    """All knobs of `fingan.sim` (defaults = `conf/sim/lift_rotate.yaml`)."""

    protocol: str = "lift_rotate"
    engine: str = "pybullet"  # pybullet | mujoco (`fingan.sim.engine.make_scene`)
    # 1/1000 s and 100 iterations: fingertip forces reach the squeeze torque and outcomes have
    # converged (halving the step changes <= 5% of them: tests/test_sim.py, benchmarks/bench_sim.py).
    time_step: float = 0.001
    solver_iterations: int = 100
    gravity: float = 9.81
    # approach: the scene is turned so the approach points down (a top-down pick: the object hangs in the
    # fingers, the frame convention of the mesh does not matter); object_z: gravity along -z of the
    # object frame (YCB's upright pose), the hand comes from wherever the grasp says.
    gravity_direction: str = "approach"
    friction: float = 0.5  # object lateral friction = the effective hand-object coefficient
    spinning_friction: float = 0.002  # m (torsional friction length, Bullet's spinningFriction)
    rolling_friction: float = 0.0001  # m
    density: float = 500.0  # kg/m^3 (hollow household objects: 300-700)
    mass_min: float = 0.01  # kg: every simulated mass (measured or from density) clamped to stay simulable
    mass_max: float = 2.0
    # Object collision geometry (`fingan.sim.assets.collision_parts`): coacd (CoACD convex decomposition
    # of the mesh itself: parts hug the surface, handles and cavities are kept), vhacd (pybullet.vhacd,
    # voxel based: bulges 2-3 mm outside the mesh), or hull (one convex hull: instant, but fills
    # concavities). Decompositions are cached on disk by mesh hash + these settings.
    collision: str = "coacd"
    coacd_threshold: float = 0.02  # CoACD concavity limit (fraction of the bbox diagonal); lower = tighter
    coacd_preprocess: str = "off"  # off: the mesh is already watertight; on/auto: CoACD remeshes it first
    coacd_resolution: int = 1000  # surface samples per part for CoACD's concavity estimate
    coacd_mcts_iterations: int = 60  # CoACD's cutting-plane search budget
    coacd_mcts_nodes: int = 12
    coacd_max_hulls: int = -1  # -1 = no limit (merging to fewer parts bulges)
    # CoACD only where the convex hull bulges: the hull is used when its 90th-percentile bulge outside
    # the mesh is within hull_max_bulge (balls, fruit, boxes with square edges: one part, not hundreds)
    coacd_hull_first: bool = True
    hull_max_bulge: float = 0.001  # m
    hull_max_vertices: int = 0  # > 0: a hull keeps at most this many vertices (farthest-point subset)
    # Every convex part thinned to the fewest vertices that keep its full hull within this distance
    # (fingan.sim.assets.thin_hull: inside the full hull, Hausdorff <= hull_tolerance); PyBullet's
    # convex contacts slow with the vertex count (a ball's 8000-vertex hull: 3 ms per step). 0 = off.
    hull_tolerance: float = 0.0005  # m
    coacd_seed: int = 0
    vhacd_resolution: int = 100000
    vhacd_max_hulls: int = 32  # VHACD depth (maximum clipping stages)
    vhacd_concavity: float = 0.0025
    collision_margin: float = 0.0005  # m, Bullet's contact margin on the object (PyBullet's default: 1 mm)
    # m: Bullet keeps a contact point, and tests a compound's parts, within this distance (its default
    # 2 cm keeps ~100 contact points between a hand and a 400-part cup; 1 cm: about 80, -11% step time)
    contact_breaking_threshold: float = 0.01
    # s a decomposition may take (it runs in a child process); longer: that object's rows are errors
    decomposition_timeout: float = 300.0
    # where `collision`'s decomposition fails (timeout, crash, no part): these instead, in order, with a
    # warning. coacd_coarse: CoACD at the coacd_coarse_* settings (seconds where the full search takes
    # over 30 min; p90 bulge 0.1-0.3 mm on 4 such random_urdfs objects); vhacd: voxel based, seconds,
    # bulges 1-3 mm; hull. [] = the object's rows are errors.
    collision_fallback: List[str] = field(default_factory=lambda: ["coacd_coarse", "vhacd"])
    coacd_coarse_threshold: float = 0.05
    coacd_coarse_mcts_iterations: int = 20
    coacd_coarse_mcts_nodes: int = 8
    cache_dir: Optional[str] = None  # null = fingan.paths.cache_dir() / "collision"
    # sim.engine=mujoco: contact margin (m) of the hand's convex geoms and the object's parts (MuJoCo adds
    # the two; a contact pushes and counts as penetration from there). null = PyBullet's own margins
    # (collision_margin on the object, 1 mm on the hand's hulls, boxes exact): the same surfaces as the
    # PyBullet scene. 0 = the geometry as it is.
    mujoco_margin: Optional[float] = None
    # invalid_grasp: the hand at the scored pose and q penetrates the collision geometry deeper than
    # this. The planner accepts 2 mm into the true mesh, a decomposition may bulge ~1 mm and the engine
    # keeps a ~1 mm margin: 4 mm.
    invalid_depth: float = 0.004  # m
    finger_backoff: float = 0.1  # rad: closing starts from the scored q opened by this much per joint
    close_time: float = 1.5  # s at most for contact-latched closing
    squeeze_angle: float = 0.3  # rad: squeeze targets this far beyond the contact angle
    squeeze_time: float = 0.2  # s of squeezing at the rated torques, gravity still off
    # expelled_at_squeeze: the object moved this far in the palm frame while closing / squeezing.
    expel_translation: float = 0.04  # m (fingers closing on a free object draw it a few cm)
    expel_rotation: float = 0.5  # rad
    gravity_ramp_time: float = 0.25  # s, gravity 0 -> 1 linearly (a sudden load would be a jolt)
    settle_time: float = 0.15  # s under full gravity before lifting
    lift_height: float = 0.2  # m, straight up (against gravity)
    lift_time: float = 0.6  # s (peak speed 0.5 m/s)
    # Rotation about a horizontal axis through the object's COM: the palm-frame axis `rotate_axis`
    # made horizontal (its component along gravity removed), so the load turns relative to the hand.
    rotate_angle: float = math.pi / 2  # rad: +angle, then -angle
    rotate_axis: List[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])  # palm frame
    rotate_time: float = 0.5  # s per `rotate_angle` of travel
    hold_time: float = 0.3  # s at the end, held at -rotate_angle
    min_contact_links: int = 2  # hand links touching the object after closing, else close_failed
    max_translation: float = 0.04  # m, object COM displacement in the palm frame under load
    max_rotation: float = 0.785  # rad, object rotation in the palm frame under load
    max_speed: float = 10.0  # m/s: faster means the simulation exploded (unstable)
    max_hand_error: float = 0.02  # m: palm this far from its commanded path = unstable
    max_wall_s: float = 60.0  # s of wall time per simulated grasp (after its scene is built) -> unstable
    check_every: int = 4  # steps between outcome checks
    jitter_translation: float = 0.0  # m, std of a seeded perturbation of the grasp pose (0 = none)
    jitter_rotation: float = 0.0  # rad
    gui: bool = False
    n_jobs: int = 1
    hand: HandDrive = field(default_factory=HandDrive)
    disturbance: Disturbance = field(default_factory=Disturbance)

    def __post_init__(self) -> None:
        if self.protocol not in SIM_PROTOCOLS:
            raise ValueError(
                f"sim.protocol={self.protocol!r}: choose one of {SIM_PROTOCOLS} "
                "(sim=lift_rotate | sim=disturbance)"
            )
        if self.mujoco_margin is not None and not 0 <= self.mujoco_margin < 0.01:
            raise ValueError(f"sim.mujoco_margin={self.mujoco_margin} m: use 0 to 0.01 (e.g. 0.001)")
        if self.engine not in SIM_ENGINES:
            raise ValueError(f"sim.engine={self.engine!r}: choose one of {SIM_ENGINES}")
        if self.gravity_direction not in ("approach", "object_z"):
            raise ValueError(f"sim.gravity_direction={self.gravity_direction!r}: use approach or object_z")
        if self.collision not in ("coacd", "vhacd", "hull"):
            raise ValueError(f"sim.collision={self.collision!r}: use coacd, vhacd or hull")
        bad = [m for m in self.collision_fallback if m not in COLLISION_FALLBACKS]
        if bad:
            raise ValueError(
                f"sim.collision_fallback: unknown {bad}; use a list of {', '.join(COLLISION_FALLBACKS)} ([] = none)"
            )
        if self.coacd_preprocess not in ("off", "on", "auto"):
            raise ValueError(f"sim.coacd_preprocess={self.coacd_preprocess!r}: use off, on or auto")
        if not 0 < self.coacd_threshold <= 1:
            raise ValueError(f"sim.coacd_threshold={self.coacd_threshold} must be in (0, 1]")
        if not self.decomposition_timeout > 0:
            raise ValueError(f"sim.decomposition_timeout={self.decomposition_timeout} s: use a positive time")
        if not 0 <= self.collision_margin <= 0.01:
            raise ValueError(f"sim.collision_margin={self.collision_margin} m: use 0 to 0.01 (e.g. 0.0005)")
        if not 0 <= self.hull_tolerance <= 0.005:
            raise ValueError(
                f"sim.hull_tolerance={self.hull_tolerance} m: use 0 (off) to 0.005 (e.g. 0.0005)"
            )
        if not 0.0005 <= self.contact_breaking_threshold <= 0.05:
            raise ValueError(
                f"sim.contact_breaking_threshold={self.contact_breaking_threshold} m: use 0.0005 to 0.05 (e.g. 0.01)"
            )
        if not 0 < self.time_step <= 0.02:
            raise ValueError(f"sim.time_step={self.time_step} s is not a usable physics step (try 1/1000)")
        axis = [float(x) for x in self.rotate_axis]
        if len(axis) != 3 or not math.isfinite(sum(axis)) or math.hypot(*axis) < 1e-9:
            raise ValueError(f"sim.rotate_axis={list(self.rotate_axis)}: need a non-zero 3-vector")
        self.rotate_axis = axis
        if isinstance(self.hand, Mapping):
            self.hand = HandDrive(**dict(self.hand))
        if isinstance(self.disturbance, Mapping):
            self.disturbance = Disturbance(**dict(self.disturbance))

    @classmethod
    def from_cfg(cls, cfg: Any | None) -> "SimSettings":
        """From `cfg.sim` (DictConfig or dict); unknown keys are an error that names them."""
        if cfg is None:
            return cls()
        cfg = {k: v for k, v in dict(_plain(cfg)).items() if k != "name"}
        known = {f.name for f in dataclasses.fields(cls)}
        extra = sorted(set(cfg) - known)
        if extra:
            raise ValueError(f"unknown sim settings {extra}; known: {sorted(known)}")
        for key, sub in (("hand", HandDrive), ("disturbance", Disturbance)):
            if key in cfg and isinstance(cfg[key], Mapping):
                sub_known = {f.name for f in dataclasses.fields(sub)}
                bad = sorted(set(cfg[key]) - sub_known)
                if bad:
                    raise ValueError(f"unknown sim.{key} settings {bad}; known: {sorted(sub_known)}")
                cfg[key] = sub(**cfg[key])
        if cfg.get("friction") is None:
            cfg.pop("friction", None)
        return cls(**cfg)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class SimConfig(SimSettings):
    """`sim=...`: SimSettings plus the option's name."""

    name: str = "lift_rotate"


# ============================================================================================
# report: conf/report.yaml's `report:`


@dataclass
class ReportOptions:
    """The `report:` config node as a typed object (see conf/report.yaml for each key)."""

    inputs: List[str] = field(default_factory=list)
    sweep_dir: Optional[str] = None
    sim_inputs: List[str] = field(default_factory=list)
    pick_inputs: List[str] = field(default_factory=list)  # fingan.pick run folders: a pick report of its own
    out_dir: Optional[str] = None  # None: the run's output folder (run_report)
    top_k: int = 10
    rank_by: str = "epsilon"  # RANK_BY
    alpha: float = 0.001
    zero_method: str = "wilcox"
    min_pairs: int = 5
    baseline: str = "annealing"
    extra_baselines: List[str] = field(default_factory=lambda: ["heuristic", "untrained"])
    treatment: str = "multifingan"
    ablation_method: str = "multifingan"
    full_variant: str = "none"
    table1_metrics: List[str] = field(
        default_factory=lambda: [
            "epsilon",
            "legacy_epsilon",
            "interpenetration_cm3",
            "penetration_depth_mm",
            "time_s",
            "force_closure_rate",
        ]
    )
    test_metrics: List[str] = field(
        default_factory=lambda: ["epsilon", "legacy_epsilon", "interpenetration_cm3", "time_s"]
    )
    ablation_metrics: List[str] = field(
        default_factory=lambda: ["epsilon", "legacy_epsilon", "interpenetration_cm3"]
    )
    ablation_test_metrics: List[str] = field(default_factory=lambda: ["epsilon", "interpenetration_cm3"])
    figures: bool = True
    hist_bins: int = 20
    n_picture_objects: int = 3
    check_summary: bool = True

    @classmethod
    def from_cfg(cls, cfg: Any) -> "ReportOptions":
        """From `cfg.report` (DictConfig or mapping); unknown keys are an error that names them. The
        values are checked against the report's metrics and tests by `fingan.report.build.check_options`."""
        data = _plain(cfg) if isinstance(cfg, DictConfig) else dict(cfg)
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown report.* keys {unknown}; known keys: {sorted(known)}")
        opts = cls(**data)
        opts.inputs = [str(i) for i in (opts.inputs or [])]
        opts.sim_inputs = [str(i) for i in (opts.sim_inputs or [])]
        return opts

    def command(self) -> str:
        """The canonical command line that rebuilds this report."""
        parts = ["python -m fingan.report"]
        if self.inputs:
            parts.append("report.inputs=[" + ",".join(display_path(i) for i in self.inputs) + "]")
        if self.sweep_dir:
            parts.append(f"report.sweep_dir={display_path(self.sweep_dir)}")
        if self.sim_inputs:
            parts.append("report.sim_inputs=[" + ",".join(display_path(i) for i in self.sim_inputs) + "]")
        if self.out_dir:
            parts.append(f"report.out_dir={display_path(self.out_dir)}")
        parts += [
            f"report.rank_by={self.rank_by}",  # the tables' ranking: omitted, a rerun would use the default
            f"report.top_k={self.top_k}",
            f"report.alpha={self.alpha:g}",
            f"report.zero_method={self.zero_method}",
        ]
        return " ".join(parts)


# ============================================================================================
# the pipeline: conf/pipeline.yaml's `pipeline:`


@dataclass
class StageOverrides:
    """`pipeline.overrides`: extra overrides of each stage."""

    generate: List[str] = field(default_factory=list)
    train: List[str] = field(default_factory=list)
    # the baseline gets 3000 evaluations (generation: 800)
    evaluate: List[str] = field(default_factory=lambda: ["baseline.steps=33000", "baseline.n_chains=32"])
    # random_urdfs meshes decompose in seconds; one that CoACD searches for minutes is left out
    simulate: List[str] = field(default_factory=lambda: ["sim.n_jobs=2", "sim.decomposition_timeout=60"])
    report: List[str] = field(default_factory=list)


@dataclass
class PipelineSimulate:
    """`pipeline.simulate`: which grasps of each evaluation the simulation stage executes."""

    top_k: int = 3  # per object and method
    rank_by: str = "execution"  # RANK_BY (fingan.results)


@dataclass
class PipelineConfig:
    """`pipeline:` (fingan.pipeline; conf/pipeline.yaml documents every key)."""

    out_dir: str = "outputs/pipeline/${dataset.name}-${profile_name}"
    stages: List[str] = field(default_factory=lambda: ["generate", "train", "evaluate", "simulate", "report"])
    methods: List[str] = field(default_factory=lambda: ["multifingan", "annealing"])
    eval_split: str = "all"  # train | unseen | all
    extra_datasets: List[str] = field(default_factory=list)
    dataset_roots: Dict[str, str] = field(
        default_factory=lambda: {
            "ycb": "${oc.env:FINGAN_SHARED,../shared}/datasets/ycb",
            "egad": "${oc.env:FINGAN_SHARED,../shared}/datasets/egad",
        }
    )
    report_dir: str = "reports"
    force: List[str] = field(default_factory=list)
    keep_going: bool = True
    python: Optional[str] = None  # null: this interpreter
    overrides: StageOverrides = field(default_factory=StageOverrides)
    simulate: PipelineSimulate = field(default_factory=PipelineSimulate)


# ============================================================================================
# sampling: conf/sample.yaml (its top level)


@dataclass
class SampleDataConfig:
    root: Optional[str] = None  # null = the dataset folder the checkpoint was trained on


@dataclass
class SampleConfig:
    """conf/sample.yaml, the whole file (fingan.sample.run_sample; the YAML documents every key)."""

    seed: int = 0
    checkpoint: Optional[str] = None
    object: Optional[str] = None
    views: Any = "val"  # val | train | all | a list of view indices
    max_views: Optional[int] = 5
    data: SampleDataConfig = field(default_factory=SampleDataConfig)
    image: Optional[str] = None
    mesh: Optional[str] = None
    mesh_units: str = "auto"
    n: int = 110
    class_choice: Optional[str] = None
    rank_by: str = "epsilon"  # RANK_BY; rank_by=execution's limits: `ranking`
    picture_top_k: int = 4
    # torch threads; 1 is fastest on 2 cores (0.46 s against 0.54 s per 110 grasps: the epsilon hull
    # worker takes the other core, benchmarks/bench_sample.py); null = torch's default
    threads: Optional[int] = 1
    output_dir: Optional[str] = None
    grasp: GraspConfig = field(default_factory=GraspConfig)  # the `grasp` group
    ranking: RankingLimits = field(default_factory=RankingLimits)  # the `ranking` group
    refine: RefineOverrides = field(default_factory=RefineOverrides)
    profile_name: str = "default"  # set by the profile
    # Set by profile=quick|tiny for the other commands (the profiles are global); sample reads none of them.
    baseline: Optional[Dict[str, Any]] = None
    render: Optional[Dict[str, Any]] = None
    generate: Optional[Dict[str, Any]] = None
    train: Optional[Dict[str, Any]] = None
    val: Optional[Dict[str, Any]] = None
    loss: Optional[Dict[str, Any]] = None  # profile=standard's training levers
    model: Optional[Dict[str, Any]] = None
    eval: Optional[Dict[str, Any]] = None
    complete: Optional[Dict[str, Any]] = None
    train_data: Optional[Dict[str, Any]] = None
    pick: Optional[Dict[str, Any]] = None


# ============================================================================================
# tracking: conf/tracking/*.yaml


@dataclass
class MlflowTrackingConfig:
    backend: str = "mlflow"
    uri: str = "sqlite:///${oc.env:FINGAN_MLFLOW_DB,mlflow.db}"
    artifact_location: Optional[str] = "${oc.env:FINGAN_MLFLOW_ARTIFACTS,mlartifacts}"
    experiment: str = "fingan"


@dataclass
class NoTrackingConfig:
    backend: str = "none"


# ============================================================================================
# registration and typed access

# ConfigStore name (group `schema`) -> dataclass. The YAML file of each group option (or the
# command config holding a typed node) names its schema as `- /schema/<name>@<package>`.
SCHEMAS: dict[str, type] = {
    "dataset": DatasetConfig,
    "dataset_primitives": PrimitivesDatasetConfig,
    "dataset_union": UnionDatasetConfig,
    "hand": HandConfig,
    "grasp": GraspConfig,
    "baseline": BaselineConfig,
    "render": RenderConfig,
    "camera": CameraConfig,
    "perception": PerceptionConfig,
    "complete_train": CompletionTrainConfig,
    "pick": PickConfig,
    "labels": LabelsConfig,
    "model": ModelConfig,
    "encoder_small": SmallEncoderConfig,
    "encoder_resnet50": ResNet50EncoderConfig,
    "loss": LossConfig,
    "train": TrainConfig,
    "refine": RefineConfig,
    "refine_overrides": RefineOverrides,
    "val": ValConfig,
    "data": DataConfig,
    "generate": GenerateConfig,
    "pipeline": PipelineConfig,
    "sample": SampleConfig,
    "method_multifingan": MultiFinGANMethodConfig,
    "method_annealing": AnnealingMethodConfig,
    "method_heuristic": HeuristicMethodConfig,
    "method_untrained": UntrainedMethodConfig,
    "eval": EvalConfig,
    "sim": SimConfig,
    "ranking": RankingLimits,
    "report": ReportOptions,
    "tracking_mlflow": MlflowTrackingConfig,
    "tracking_none": NoTrackingConfig,
}


def register() -> None:
    """Store every schema in Hydra's ConfigStore (idempotent; the package does it on import)."""
    cs = ConfigStore.instance()
    for name, node in SCHEMAS.items():
        cs.store(group="schema", name=name, node=node, provider="fingan")


def _plain(cfg: Any) -> Any:
    """Plain containers all the way down (DictConfig nodes resolved, dataclass instances as dicts)."""
    if isinstance(cfg, (DictConfig, ListConfig)):
        return OmegaConf.to_container(cfg, resolve=True)
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        return dataclasses.asdict(cfg)
    if isinstance(cfg, Mapping):
        return {k: _plain(v) for k, v in cfg.items()}
    if isinstance(cfg, (list, tuple)):
        return [_plain(v) for v in cfg]
    return cfg


def _clean(node: DictConfig, data: dict) -> dict:
    """The entries of `data` that `node` (a structured config) takes: unknown keys and None where the
    field does not allow None are left out (they take the default)."""
    out = {}
    for key, value in data.items():
        if not isinstance(key, str) or key not in node.keys():  # (`in` is False for a MISSING value)
            continue
        child = node._get_node(key)
        if value is None and not child._is_optional():
            continue
        if (
            isinstance(value, dict)
            and isinstance(child, DictConfig)
            and dataclasses.is_dataclass(OmegaConf.get_type(child))
        ):
            value = _clean(child, value)
        out[key] = value
    return out


@functools.lru_cache(maxsize=256)
def _settings_cached(cls: type, blob: str) -> Any:
    base = OmegaConf.structured(cls)
    merged = OmegaConf.merge(base, _clean(base, json.loads(blob)))
    return OmegaConf.to_object(merged)


def settings(cls: type[T], cfg: Any = None) -> T:
    """`cfg` (a DictConfig, a mapping, None or already a `cls`) as a `cls` instance: the schema's
    defaults for what `cfg` does not set (see the module doc); a value of the wrong type raises
    omegaconf's ValidationError naming the key."""
    if isinstance(cfg, cls):
        return cfg
    plain = _plain(cfg) or {}
    if not isinstance(plain, dict):
        raise TypeError(f"{cls.__name__}: expected a mapping, got {type(cfg).__name__}")
    return copy.deepcopy(_settings_cached(cls, json.dumps(plain, sort_keys=True, default=str)))


def default_value(cls: type, key: str) -> Any:
    """The schema default of `cls.key` (dotted keys reach into nested schemas)."""
    obj: Any = settings(cls)
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def compose_config(
    config_name: str | None = None, overrides: list[str] | None = None, *, return_hydra_config: bool = False
) -> DictConfig:
    """Compose `conf/<config_name>.yaml` (None: an empty primary config) with `overrides`, inside or
    outside a running Hydra app: the global Hydra state is restored afterwards."""
    backup = get_gh_backup()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            return compose(
                config_name=config_name,
                overrides=list(overrides or []),
                return_hydra_config=return_hydra_config,
            )
    finally:
        restore_gh_from_backup(backup)


def group_config(group: str, option: str) -> DictConfig:
    """The composed config of one group option, e.g. `group_config("hand", "bh280_reference")`: its
    defaults list (schema, inherited options) applied, as `cfg.<group>` of a command would hold it."""
    return compose_config(overrides=[f"+{group}={option}"])[group]


def config_groups(config_name: str) -> list[str]:
    """The config groups a command's composed config selects (Hydra's `hydra.runtime.choices`, its own
    `hydra/...` groups left out), e.g. config_groups("plan") -> [..., "dataset", "hand"]."""
    cfg = compose_config(config_name, return_hydra_config=True)
    return [g for g in cfg.hydra.runtime.choices if not str(g).startswith("hydra/")]
