"""NodeSettings: the node's parameters validated once, for the node and for offline replay alike."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fmvnet_core.runtime.offline import node_parameters
from fmvnet_core.runtime.parameters import PARAMETERS, NodeSettings, ParameterValueError


def _settings(**values):
    warnings: list[str] = []
    return NodeSettings.from_values(values, warnings.append), warnings


def test_defaults_are_grouped_and_typed():
    settings, warnings = _settings()
    assert warnings == []
    assert settings.model.providers == ("auto",) and settings.model.threads == 0
    assert settings.sensor.fov_deg is None and settings.sensor.ring_order == "auto"
    assert settings.filtered.classes == ("unlabeled",) and settings.filtered.crop_box is None
    assert settings.input_qos.reliability == "best_effort" and settings.output_qos.reliability == "reliable"
    assert isinstance(settings.input.intensity_scale, float)


def test_numbers_are_coerced_where_the_parameter_is_a_float():
    settings, _ = _settings(intensity_scale=1, filtered_crop_box=[-1, -1, -1, 1, 1, 1], fov_up_deg=3, fov_down_deg=-25)
    assert settings.input.intensity_scale == 1.0 and isinstance(settings.input.intensity_scale, float)
    assert settings.filtered.crop_box == (-1.0, -1.0, -1.0, 1.0, 1.0, 1.0)
    assert settings.sensor.fov_deg == (3.0, -25.0)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"threads": -3}, "parameter threads must be in [0, 256], got -3"),
        ({"threads": "many"}, "parameter threads must be an integer, got 'many'"),
        ({"threads": True}, "parameter threads must be an integer, got True"),
        ({"providers": "cpu"}, "parameter providers must be a list, each item a string, got 'cpu'"),
        ({"filtered_crop_box": [0, 0, "a", 1, 1, 1]}, "parameter filtered_crop_box[2] must be a number, got 'a'"),
        ({"filtered_crop_box": [0.0, 0.0, 0.0]}, "parameter filtered_crop_box: expected 6 numbers, got 3"),
        ({"model_path": ""}, "parameter model_path is empty; pass -p model_path:=/path/to/model.onnx"),
        ({"ring_order": "random"}, "parameter ring_order must be one of auto, top_first, bottom_first"),
        ({"fov_up_deg": 1.0, "fov_down_deg": 3.0}, "parameters fov_up_deg 1 and fov_down_deg 3: up must be above down"),
        ({"ring_field": "x"}, "parameters ring_field 'x' and intensity_field 'intensity' must name two different"),
        ({"knni_window": 4, "strict_parameters": True}, "knni_window: not parameter(s) of fmvnet_node"),
    ],
)
def test_bad_values_name_the_parameter(values, message):
    with pytest.raises(ParameterValueError) as err:
        _settings(**values)
    assert message in str(err.value)


def test_unknown_names_are_warned_with_the_nearest_parameter_unless_strict():
    settings, warnings = _settings(min_point=5)
    assert settings.input.min_points == 100
    assert warnings == ["min_point (did you mean min_points?): not parameter(s) of fmvnet_node (see "
                        "config/fmvnet_node.yaml), ignored; strict_parameters:=true makes this an error"]


REWRITE = "python -m fmvnet_core.runtime.parameter_file --write writes it anew"


def test_the_shipped_parameter_file_is_the_one_written_from_the_parameters():
    from fmvnet_core.runtime.parameter_file import parameter_file_text

    shipped = Path(__file__).resolve().parent.parent / "config" / "fmvnet_node.yaml"
    assert shipped.read_text() == parameter_file_text(), f"config/fmvnet_node.yaml differs from the parameters: {REWRITE}"


def test_the_readme_parameter_table_is_the_one_written_from_the_parameters():
    from fmvnet_core.runtime.parameter_file import readme_table, readme_with_table

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    assert readme_with_table(readme) == readme, f"the README's parameter table differs from the parameters: {REWRITE}"
    table = readme_table().splitlines()
    assert len(table) == len(PARAMETERS) + 4  # the markers, header and rule, one row each
    assert "| `intensity_scale` (live) | `1.0` | Multiplies the intensity field" in readme
    assert "| `ring_order` | `auto` | How ring values map" in readme and "One of: auto, top_first," in readme


def test_a_readme_without_the_table_markers_is_an_error_naming_them():
    from fmvnet_core.errors import DataError
    from fmvnet_core.runtime.parameter_file import TABLE_BEGIN, readme_with_table

    with pytest.raises(DataError, match="the README has no parameter table between"):
        readme_with_table(f"# fmvnet\n{TABLE_BEGIN}\n")


def test_every_field_of_the_settings_tree_is_a_parameter_or_derived_from_them():
    import dataclasses

    from fmvnet_core.runtime import parameters as p

    # InputSettings' other fields come from the sensor profile and skewing (for_sensor, from_values)
    derived = {"time_field", "time_scale", "num_rings", "max_ring_points", "read_rings"}
    sections = (p.ModelSettings, p.SensorSettings, p.InputSettings, p.FilterSettings, p.SkewSettings,
                p.InputQos, p.OutputQos, p.DiagnosticsSettings)
    leaves = [f for cls in sections for f in dataclasses.fields(cls)
              if not (cls is p.InputSettings and f.name in derived)]
    leaves += [f for f in dataclasses.fields(p.NodeSettings) if "parameter" in f.metadata]
    assert sorted(f.metadata["parameter"].name for f in leaves) == sorted(spec.name for spec in PARAMETERS)
    assert PARAMETERS[0].name == "model_path" and PARAMETERS[-1].name == "strict_parameters"
    assert p.SPECS["precision"].choices == ("auto", "fp32", "bf16", "fp16")  # from its Literal type
    assert p.SPECS["filtered_crop_box"].default == [0.0] * 6  # lists, as ROS declares them


def test_the_shipped_parameter_file_gives_the_defaults():
    assert node_parameters() == NodeSettings.from_values({s.name: s.default for s in PARAMETERS}, print)


def test_offline_replay_validates_parameters_with_the_node_code(tmp_path):
    # The bag is never opened: the parameters are refused first, naming the right one.
    run = subprocess.run([sys.executable, "-m", "fmvnet_ros.cli", "replay", str(tmp_path / "missing_bag"),
                          "-p", "threads:=-3"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr
    assert "parameter threads must be in [0, 256], got -3" in run.stderr and "model_path" not in run.stderr
    assert "Traceback" not in run.stderr


@pytest.mark.parametrize("text", ["fmvnet_node: [1, 2", "just a string", "fmvnet_node: 3"])
def test_a_garbage_parameter_file_is_one_error_naming_it(tmp_path, text):
    from fmvnet_core.errors import DataError

    file = tmp_path / "params.yaml"
    file.write_text(text)
    with pytest.raises(DataError, match=f"{file}: not a ROS 2 parameter file"):
        node_parameters(file)


def test_every_parameter_is_live_or_says_why_it_is_read_only():
    from fmvnet_core.runtime.parameters import LIVE_PARAMETERS, SPECS, descriptor_text

    assert all(bool(spec.live) != bool(spec.read_only) for spec in PARAMETERS)  # live, or read-only and why
    assert {"filtered_classes", "filtered_crop_box", "intensity_scale", "min_points", "max_points",
            "diagnostics.max_processing_ms", "diagnostics.max_drop_ratio"} <= set(LIVE_PARAMETERS)
    for spec in PARAMETERS:
        text = descriptor_text(spec)
        assert text.startswith(spec.description)
        assert ("Live: a new value applies from the next" in text) == (spec.name in LIVE_PARAMETERS)
    assert "applies from the next /diagnostics report" in descriptor_text(SPECS["diagnostics.max_drop_ratio"])
    assert "Sensors: hdl64e, " in descriptor_text(SPECS["sensor_profile"])  # the names a robot team can pick
    assert descriptor_text(SPECS["qos.input.depth"]).endswith(
        "Read-only: the input subscription is created with this QoS; restart the node to change it.")


def test_filtered_class_names_become_the_models_ids_or_are_refused_by_name():
    from fmvnet_core.runtime.parameters import class_ids

    names = ("unlabeled", "car", "bicycle")
    assert class_ids(("car", "", "unlabeled"), names).tolist() == [1, 0]
    with pytest.raises(ParameterValueError, match=r"unknown class\(es\) cars, bus; the model's classes are unlabeled, car, bicycle"):
        class_ids(("cars", "car", "bus"), names)
