"""Typed config schemas (fingan.schemas): the YAML and the dataclass defaults agree, a misspelt key or
a wrong type is refused at composition, YAML inheritance composes what the files used to repeat."""

import dataclasses

import pytest
from hydra.errors import ConfigCompositionException
from omegaconf import MISSING, OmegaConf

from fingan import schemas
from fingan.runtime import compose
from fingan.schemas import group_config, settings

# (group, option, schema) of every option whose values the dataclass defaults restate
DEFAULT_OPTIONS = [
    ("grasp", "default", schemas.GraspConfig),
    ("baseline", "annealing", schemas.BaselineConfig),
    ("hand", "bh280", schemas.HandConfig),
    ("render", "default", schemas.RenderConfig),
    ("camera", "d435", schemas.CameraConfig),
    ("labels", "default", schemas.LabelsConfig),
    ("model", "multifingan", schemas.ModelConfig),
    ("encoder", "small", schemas.SmallEncoderConfig),
    ("encoder", "resnet50", schemas.ResNet50EncoderConfig),
    ("loss", "default", schemas.LossConfig),
    ("eval", "default", schemas.EvalConfig),
    ("method", "multifingan", schemas.MultiFinGANMethodConfig),
    ("method", "annealing", schemas.AnnealingMethodConfig),
    ("sim", "lift_rotate", schemas.SimConfig),
    ("tracking", "mlflow", schemas.MlflowTrackingConfig),
    ("tracking", "none", schemas.NoTrackingConfig),
]


def _defaults(cls, resolve: bool = True) -> dict:
    """The schema's defaults as plain containers, MISSING fields left out."""
    node = OmegaConf.structured(cls)
    plain = OmegaConf.to_container(node, resolve=resolve, throw_on_missing=False)
    return {k: plain[k] for k in node if not OmegaConf.is_missing(node, k)}


def _same(a, b, path=""):
    """Equal values of equal types (1 and 1.0 differ: a YAML int in a float field would change hashes)."""
    assert type(a) is type(b), f"{path}: {a!r} vs {b!r}"
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys {list(a)} vs {list(b)}"
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), f"{path}: {a!r} vs {b!r}"
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{i}]")
    else:
        assert a == b, f"{path}: {a!r} vs {b!r}"


@pytest.mark.parametrize("group,option,cls", DEFAULT_OPTIONS, ids=[f"{g}/{o}" for g, o, _ in DEFAULT_OPTIONS])
def test_schema_defaults_are_the_yaml_values(group, option, cls):
    yaml = OmegaConf.to_container(
        group_config(group, option), resolve=True
    )  # sim.friction: 0.5 without grasp
    defaults = _defaults(cls)
    assert set(yaml) == {f.name for f in dataclasses.fields(cls)}  # every key typed, no key untyped
    for key, value in defaults.items():
        if value in ({}, []) and yaml[key] not in ({}, []):
            continue  # a table whose home is the YAML (no schema default)
        _same(yaml[key], value, f"{group}/{option}.{key}")


def test_dataset_common_block_is_the_schema_default():
    common = OmegaConf.to_container(group_config("dataset", "_common"), resolve=True)
    defaults = _defaults(schemas.DatasetConfig)
    for key, value in common.items():
        _same(value, defaults[key], f"dataset/_common.{key}")


@pytest.mark.parametrize(
    "node,cls",
    [
        ("train", schemas.TrainConfig),
        ("refine", schemas.RefineConfig),
        ("val", schemas.ValConfig),
        ("data", schemas.DataConfig),
        ("report", schemas.ReportOptions),
        ("generate", schemas.GenerateConfig),
        ("pipeline", schemas.PipelineConfig),
    ],
)
def test_command_nodes_are_the_schema_defaults(node, cls):
    command = node if node in ("report", "generate", "pipeline") else "train"
    cfg = compose(command, ["profile=default"])
    assert OmegaConf.get_type(cfg[node]) is cls  # typed, not a plain dict
    # unresolved: pipeline.out_dir interpolates other nodes (the same text on both sides)
    _same(OmegaConf.to_container(cfg[node], resolve=False), _defaults(cls, resolve=False), node)


def test_sample_file_is_the_schema_defaults():
    cfg = compose("sample", ["profile=default"])
    assert OmegaConf.get_type(cfg) is schemas.SampleConfig
    _same(OmegaConf.to_container(cfg, resolve=True), _defaults(schemas.SampleConfig), "sample")


@pytest.mark.parametrize(
    "command,override,fragment",
    [
        ("generate", "generate.jiter=0.02", "generate.jiter"),
        ("pipeline", "pipeline.stage=[train]", "pipeline.stage"),
        ("pipeline", "pipeline.overrides.sample=['n=3']", "pipeline.overrides.sample"),
        ("train", "data.splt=unseen", "data.splt"),
        ("sample", "objct=box_00", "objct"),
        ("sample", "data.rot=/x", "data.rot"),
        ("sample", "n=many", "n"),  # wrong type
    ],
)
def test_unknown_keys_of_the_new_nodes_are_refused_by_name(command, override, fragment):
    with pytest.raises(ConfigCompositionException) as err:
        compose(command, [override])
    assert fragment in str(err.value) + str(err.value.__cause__)


def test_sample_accepts_every_profile():
    """The profiles are global: their sections for other commands compose onto sample's schema too."""
    tiny = compose("sample", ["profile=tiny"])
    assert tiny.profile_name == "tiny" and tiny.refine.steps == 8 and tiny.train.epochs == 2
    assert compose("sample", ["profile=quick"]).generate.val_views == 2
    assert compose("sample", ["profile=standard"]).train.epochs == 120


def test_new_nodes_read_through_settings_fill_the_defaults():
    g = settings(schemas.GenerateConfig, {"jitter": 0.02, "max_grasps_per_class": None})
    assert (g.jitter, g.max_grasps_per_class, g.spread, g.val_views) == (0.02, None, "band", 10)
    p = settings(schemas.PipelineConfig, {"out_dir": "out", "overrides": {"train": ["train.epochs=4"]}})
    assert p.overrides.train == ["train.epochs=4"] and p.overrides.evaluate == [
        "baseline.steps=33000",
        "baseline.n_chains=32",
    ]
    assert settings(schemas.DataConfig, None).split == "train"  # a config without `data:` (an old checkpoint)


@pytest.mark.parametrize(
    "override,fragment",
    [
        ("grasp.frction=0.3", "grasp.frction"),  # misspelt key of a group
        ("train.epoch=3", "train.epoch"),  # misspelt key of a typed command node
        ("baseline.max_jump.translaton=0.2", "translaton"),  # nested
        ("dataset.sdf.pich=0.003", "pich"),
        ("grasp.cone_edges=eight", "cone_edges"),  # wrong type
        ("train.epochs=1.5", "train.epochs"),
        ("hand.seed=null", "hand.seed"),  # None where the schema does not allow it
    ],
)
def test_bad_override_is_refused_at_composition(override, fragment):
    with pytest.raises(ConfigCompositionException) as err:
        compose("train", [override])
    assert fragment in str(err.value) + str(err.value.__cause__)


def test_good_overrides_compose_typed():
    cfg = compose("train", ["grasp.friction=1", "train.t_init=0.05"])
    assert cfg.grasp.friction == 1.0 and isinstance(cfg.grasp.friction, float)  # int -> the field's float
    assert cfg.train.t_init == 0.05


def test_every_group_option_names_its_schema():
    """Each group option composes onto a structured node: a key the schema lacks cannot be added."""
    from fingan.paths import CONF_DIR

    for path in sorted(CONF_DIR.glob("*/*.yaml")):
        group, option = path.parent.name, path.stem
        if group == "profile" or option.startswith("_"):
            continue
        node = group_config(group, option)
        assert OmegaConf.get_type(node) is not dict, f"{group}/{option} has no schema"


def test_bh280_reference_inherits_bh280():
    base = OmegaConf.to_container(group_config("hand", "bh280"))
    ref = OmegaConf.to_container(group_config("hand", "bh280_reference"))
    assert ref["name"] == "bh280_reference" and ref["urdf"] == "assets/barrett_bh280/frogger/bh280.urdf"
    assert {k: v for k, v in ref.items() if k not in ("name", "urdf")} == {
        k: v for k, v in base.items() if k not in ("name", "urdf")
    }


@pytest.mark.parametrize("name", ["ycb", "egad", "random_urdfs", "primitives"])
def test_datasets_inherit_the_common_block(name):
    common = OmegaConf.to_container(group_config("dataset", "_common"))
    cfg = OmegaConf.to_container(group_config("dataset", name))
    own = {"max_objects"} if name == "random_urdfs" else set()
    own |= {"masses", "density"} & {k for k in cfg if cfg[k] != common.get(k)}  # per-dataset masses
    assert {k: cfg[k] for k in common if k not in own} == {k: v for k, v in common.items() if k not in own}
    assert cfg["name"] == cfg["loader"] == name


def test_settings_fill_defaults_like_the_old_get():
    g = settings(schemas.GraspConfig, {"friction": 1.0, "close": {"steps": 8}, "unknown": 3})
    assert (g.friction, g.close.steps, g.close.bisect, g.cone_edges) == (1.0, 8, 7, 8)
    # None where the field takes no None: the default (as `_get(cfg, key, default)` did); an Optional keeps it
    b = settings(
        schemas.BaselineConfig, {"n_chains": None, "torch_threads": None, "collision": {"max_points": 512}}
    )
    assert (b.n_chains, b.torch_threads, b.collision.max_points, b.collision.tolerance) == (
        64,
        None,
        512,
        0.002,
    )
    assert settings(schemas.GraspConfig, None) == schemas.GraspConfig()
    assert settings(schemas.GraspConfig, g) is g
    with pytest.raises(Exception, match="cone_edges"):
        settings(schemas.GraspConfig, {"cone_edges": "eight"})


def test_settings_returns_independent_objects():
    a = settings(schemas.RefineConfig, {"steps": 8})
    a.steps = 99
    assert settings(schemas.RefineConfig, {"steps": 8}).steps == 8


def test_no_schema_default_is_missing_by_accident():
    """Fields without a default are the YAML-only tables listed here (a new MISSING needs a reason)."""
    missing = {
        (cls.__name__, f.name)
        for cls in schemas.SCHEMAS.values()
        for f in dataclasses.fields(cls)
        if f.default is MISSING
    }
    assert missing == {
        ("DatasetConfig", "name"),
        ("DatasetConfig", "loader"),
        ("PrimitivesDatasetConfig", "name"),
        ("PrimitivesDatasetConfig", "loader"),
        ("UnionDatasetConfig", "name"),
        ("UnionDatasetConfig", "loader"),
        ("HandConfig", "joint_names"),
        ("HandConfig", "joint_lower"),
        ("HandConfig", "joint_upper"),
        ("HandConfig", "joint_map"),
        ("HandConfig", "links"),
        ("HandConfig", "fingers"),
        ("LabelsConfig", "spread_bands"),
        ("LabelsConfig", "rules"),
        ("LabelsConfig", "preshapes"),
    }


def test_classifier_schema_knows_every_grasp_class():
    from fingan.model import GRASP_CLASSES

    assert schemas.ClassifierConfig().num_classes == len(GRASP_CLASSES)


def test_settings_take_a_mapping_holding_config_nodes():
    cfg = compose("objects").dataset
    d = schemas.dataset_settings({**dict(cfg), "cache": False})  # values still DictConfig nodes
    assert d.cache is False and d.sdf == schemas.SDFSettings.from_cfg(cfg.sdf) and d.name == "random_urdfs"
    p = schemas.dataset_settings({"name": "primitives", "counts": {"box": 1}})  # loader defaults to the name
    assert (p.loader, p.counts, p.size_range) == ("primitives", {"box": 1}, [0.04, 0.12])


def test_refinement_settings_have_one_name():
    from fingan.model.refinement import with_overrides

    assert compose("train", ["refine.steps=32"]).refine.steps == 32  # the settings
    for name in ("evaluate", "sample"):  # overrides of the checkpoint's
        assert compose(name, ["refine.steps=32"]).refine.steps == 32
    with pytest.raises(ConfigCompositionException):
        compose("evaluate", ["method.refine.steps=32"])  # the old evaluate key
    with pytest.raises(ConfigCompositionException):
        compose("sample", ["refine.stepz=32"])
    ckpt = {"offset": 0.005, "steps": 16, "bisect": 5}
    assert (
        with_overrides(ckpt, compose("evaluate", ["profile=default"]).refine) == ckpt
    )  # nothing set: the checkpoint's
    assert with_overrides(ckpt, compose("sample", ["refine.steps=32"]).refine) == {**ckpt, "steps": 32}


def test_t0_fallback_is_the_train_default():
    import inspect

    from fingan.model.sampling import sample_core, sample_grasps

    assert compose("train").train.t_init == schemas.TrainConfig.t_init == "approach"
    for fn in (sample_core, sample_grasps):
        assert inspect.signature(fn).parameters["t_init_mode"].default == schemas.TrainConfig.t_init
