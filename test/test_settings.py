# SPDX-License-Identifier: BSD-3-Clause
"""The settings schema is the one source: config classes, CLI, node, config file, README."""

import dataclasses
import math
from pathlib import Path
import subprocess
import sys

import pytest
import yaml

from body_tracker import settings
from body_tracker.cli import build_parser, tracker_config
from body_tracker.errors import InputError
from body_tracker.prior import PriorConfig
from body_tracker.recovery import RecoveryConfig
from body_tracker.settings import NODE_SETTINGS, SETTINGS, TRACKER_SETTINGS, default
from body_tracker.tracker import TrackerConfig, config_from

REPO = Path(__file__).resolve().parents[1]
CODE_ONLY = {"sampling", "prior.sigmas"}  # settings.py's docstring gives the reasons
TRACK = [
    "track",
    "--mobo",
    "m",
    "--subject",
    "s",
    "--walk",
    "w",
    "--cameras",
    "a",
    "--calib",
    "c",
    "--init",
    "i",
    "--out",
    "o",
]


def _targets(obj, prefix=""):
    for f in dataclasses.fields(obj):
        name = prefix + f.name
        value = getattr(obj, f.name)
        if f.name in ("prior", "recovery") and not prefix:
            yield from _targets(value, f.name + ".")
        elif f.name == "lambdas":
            yield from (f"lambdas.{m}" for m in value)
        else:
            yield name


def test_every_config_field_is_a_setting_and_defaults_come_from_the_schema():
    cfg = TrackerConfig()
    targets = {s.target for s in TRACKER_SETTINGS}
    assert set(_targets(cfg)) - CODE_ONLY == targets
    for s in TRACKER_SETTINGS:
        value = settings._get(cfg, s.target)
        if s.name == "measurements":  # empty: the model's set
            assert value == settings.default_measurements(cfg.model) and default(s.name) == ()
        else:
            assert value == default(s.name), s.name
    assert dataclasses.asdict(PriorConfig()) == {
        **settings.section_defaults("prior"),
        "sigmas": {},
    }
    assert dataclasses.asdict(RecoveryConfig()) == settings.section_defaults("recovery")
    assert config_from({}) == cfg


def test_names_flags_and_reasons():
    names = [s.name for s in SETTINGS]
    assert len(set(names)) == len(names)
    for s in TRACKER_SETTINGS:
        assert s.flag and s.flag.startswith("--") and not s.reason, s.name
        assert s.default == () or s.check(s.default) == s.default, s.name
    for s in NODE_SETTINGS:
        assert s.flag is None and s.reason and not s.target, s.name
    assert all(s.description for s in SETTINGS)


def _other_value(s):
    """A valid value of ``s`` other than its default."""
    d = default(s.name)
    if s.kind is bool:
        return not d
    if s.name == "model":
        # a model whose default measurements are walking's, so that only the model changes
        return "full"
    if s.choices and s.kind is not list:
        return next(c for c in s.choices if c != d)
    if s.kind is list:
        return ("edge", "ridge")
    if s.kind is int:
        return d + 1 if s.high is None or d + 1 <= s.high else d - 1
    hi = s.high if s.high is not None and math.isfinite(s.high) else d + 1.0
    return (d + hi) / 2 if (d + hi) / 2 != d else (d + s.low) / 2


def _as_cli(s, value):
    if s.kind is bool:
        return [s.flag, "on" if value else "off"] if s.bool_style == "onoff" else [s.flag]
    return [s.flag, ",".join(value) if s.kind is list else str(value)]


def test_the_foreground_threshold_has_one_default():
    """Every function that thresholds the foreground defaults to the setting's value."""
    import inspect

    from body_tracker import background, measurements, shape

    functions = (
        background.ghost_fraction,
        background.estimate_background,
        background.write_backgrounds,
        measurements.estimate_gain,
        measurements.estimate_exposure,
        measurements.CameraFrame.__init__,
        measurements.warm_up,
        shape.fit_shape,
    )
    for fn in functions:
        got = inspect.signature(fn).parameters["threshold"].default
        assert got == default("background_threshold"), fn.__qualname__


def test_no_options_give_the_default_config():
    assert tracker_config(build_parser().parse_args(TRACK)) == TrackerConfig()


@pytest.mark.parametrize("name", [s.name for s in TRACKER_SETTINGS])
def test_each_option_sets_its_setting_only(name):
    s = settings.setting(name)
    value = _other_value(s)
    s.check(value)
    cfg = tracker_config(build_parser().parse_args(TRACK + _as_cli(s, value)))
    expected = config_from({name: value})
    assert cfg == expected
    assert settings._get(cfg, s.target) == (tuple(value) if s.kind is list else value)
    changed = [
        t.target
        for t in TRACKER_SETTINGS
        if settings._get(cfg, t.target) != settings._get(TrackerConfig(), t.target)
    ]
    # an empty measurements setting means the model's own set, which follows the model
    follows = ["measurements"] if name == "model" else []
    assert changed in ([s.target], [s.target] + follows), changed
    if follows:
        assert cfg.measurements == settings.default_measurements(value)


@pytest.mark.parametrize(
    "name, bad",
    [
        ("particles", "-1"),
        ("layers", "21"),
        ("survival", "0"),
        ("lambda_edge", "1.0"),
        ("exposure", "bright"),
        ("seed", "-1"),
        ("measurements", "edge,edges"),
        ("outlier_z", "nan"),
        ("recovery", "maybe"),
        ("loss_support", "x"),
    ],
)
def test_a_bad_option_is_one_line_naming_it(name, bad):
    flag = settings.setting(name).flag
    r = subprocess.run(
        [sys.executable, "-m", "body_tracker.cli", *TRACK, flag, bad],
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2 and len(lines) == 1 and flag in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_config_validation_names_the_setting():
    for kwargs, needle in [
        ({"particles": -1}, "particles"),
        ({"ess_threshold": 1.5}, "ess_threshold"),
        ({"prior": PriorConfig(velocity=2.0)}, "prior.velocity"),
        ({"recovery": RecoveryConfig(history=0)}, "recovery.history"),
        ({"lambdas": {"edge": 1.0}}, "lambdas.edge"),
        ({"estimate": "median"}, "estimate"),
        ({"measurements": ("edge", "edge")}, "measurements"),
    ]:
        with pytest.raises(InputError, match=needle.replace(".", r"\.")):
            TrackerConfig(**kwargs).validate()
    TrackerConfig(outlier_z=math.inf, ground_sigma=math.inf, lambdas={"edge": 0.5}).validate()
    with pytest.raises(ValueError, match="recovery.noise"):
        RecoveryConfig(noise=0.5).validate()


def test_particles_zero_is_the_models_own_count():
    """0 particles: the full model's 2000 (it loses a limb on fewer runs), the others' 1000."""
    assert TrackerConfig(model="full").effective_particles == 2000
    for model in ("walking", "lower_body", "single_limb"):
        assert TrackerConfig(model=model).effective_particles == 1000
    assert TrackerConfig(model="full", particles=300).effective_particles == 300
    assert settings.setting("particles").default == 0


def test_islands_zero_is_the_models_own_count_tracked_both_ways():
    """0 islands: one tracking one way; tracked both ways the full model's own count."""
    assert settings.ISLANDS_BOTH_WAYS["full"] == 3
    assert TrackerConfig(model="full").effective_islands == 1  # the node: forward only
    assert TrackerConfig(model="full").islands_for(both_ways=True) == 3
    for model in ("walking", "lower_body", "single_limb"):
        assert TrackerConfig(model=model).islands_for(both_ways=True) == 1
        assert TrackerConfig(model=model).effective_islands == 1
    assert TrackerConfig(model="full", islands=2).islands_for(both_ways=False) == 2
    assert TrackerConfig(model="full", islands=1).islands_for(both_ways=True) == 1
    assert settings.setting("islands").default == 0
    one = TrackerConfig(model="full", particles=1)
    assert one.islands_for(both_ways=True) == 1  # one a particle
    with pytest.raises(InputError, match=r"islands: 2 is more than the particles \(1\)"):
        TrackerConfig(model="full", particles=1, islands=2).validate()


def test_ranges_and_choices():
    s = settings.setting("survival")
    assert s.range_text() == "(0, 1]" and s.check(1.0) == 1.0
    for bad in (0.0, 1.5, math.nan, "a", True):
        with pytest.raises(InputError, match="^survival: "):
            s.check(bad)
    assert settings.setting("outlier_z").check(math.inf) == math.inf
    assert settings.setting("particles").closed_finite_range() == (0, 1_000_000)
    assert settings.setting("outlier_z").closed_finite_range() is None
    with pytest.raises(InputError, match="integer"):
        settings.setting("particles").check(2.5)


def test_the_config_file_is_the_generated_one():
    text = (REPO / "config" / "tracker.yaml").read_text()
    assert text == settings.yaml_text(), (
        "run: python -m body_tracker.settings --yaml > config/tracker.yaml"
    )
    params = yaml.safe_load(text)["/**"]["ros__parameters"]
    assert list(params) == [s.name for s in SETTINGS]
    for s in SETTINGS:
        want = list(s.default) if s.kind is list else s.default
        assert params[s.name] == want and type(params[s.name]) is type(want), s.name


def test_the_readme_table_is_the_generated_one():
    section = settings.readme_section((REPO / "README.md").read_text())
    assert section == settings.markdown_table(), (
        "run: python -m body_tracker.settings --readme README.md"
    )
    for s in SETTINGS:
        assert f"| `{s.name}` |" in section


class _FakeNode:
    """Stands in for rclpy's Node.declare_parameter: returns the default (or a given value)."""

    def __init__(self, given=None):
        self.given, self.descriptors = given or {}, {}

    def declare_parameter(self, name, default, descriptor):
        from types import SimpleNamespace

        self.descriptors[name] = descriptor
        if name in self.given:
            return SimpleNamespace(value=self.given[name])
        # an empty list is declared by its type and has no value
        return SimpleNamespace(
            value=default if type(default) in (bool, int, float, str, list) else None
        )


def test_the_node_declares_every_setting_with_its_schema():
    pytest.importorskip("rclpy")
    from body_tracker.nodes.common import Parameters, declare_setting

    node = _FakeNode()
    p = Parameters(node)
    values = {s.name: declare_setting(p, s) for s in SETTINGS}
    assert list(node.descriptors) == [s.name for s in SETTINGS]
    for s in SETTINGS:
        d = node.descriptors[s.name]
        assert d.description == s.description and d.read_only
        assert values[s.name] == default(s.name), s.name
        rng = s.closed_finite_range()
        ranges = list(d.integer_range) + list(d.floating_point_range)
        assert (rng is None) == (not ranges), s.name
        if rng:
            assert (ranges[0].from_value, ranges[0].to_value) == rng
        if s.has_range:
            assert s.range_text() in d.additional_constraints
    bad = Parameters(_FakeNode({"loss_support": 1.0}))
    with pytest.raises(InputError, match=r"^parameter 'loss_support': must lie in \(0, 1\)"):
        declare_setting(bad, settings.setting("loss_support"))
    bad = Parameters(_FakeNode({"measurements": ["edge", "nope"]}))
    with pytest.raises(InputError, match="parameter 'measurements': unknown nope"):
        declare_setting(bad, settings.setting("measurements"))


def test_the_schemas_written_out_choices_are_the_modules_own():
    """settings.py writes out what the image modules define, so that it imports none of them."""
    from body_tracker import background, measurements, settings, shape

    assert settings.MEASUREMENTS == measurements.MEASUREMENTS
    assert settings.THESIS_MEASUREMENTS == measurements.THESIS_MEASUREMENTS
    assert settings.EXPOSURES == measurements.EXPOSURES
    assert settings.SHAPES == shape.SHAPES
    assert settings.FOREGROUND_THRESHOLD == background.FOREGROUND_THRESHOLD


def test_the_filter_and_the_schema_load_no_image_code():
    """The filter knows nothing of images: importing it (or the settings) loads no OpenCV."""
    import subprocess
    import sys

    for module in ("body_tracker.filter", "body_tracker.settings", "body_tracker.prior"):
        code = (
            f"import sys, {module}; "
            "bad = [m for m in ('cv2', 'scipy', 'numba', 'rclpy') if m in sys.modules]; "
            "print(','.join(bad))"
        )
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert r.returncode == 0 and r.stdout.strip() == "", (module, r.stdout, r.stderr)
