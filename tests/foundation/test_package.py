"""The package's foundations: version, lazy torch, packaged schemas, the CLI's error path."""

from __future__ import annotations

import subprocess
import sys
import tomllib

import pytest

import paad_data
from paad_data.config import ExtractConfig, config_to_toml, load_config
from paad_data.errors import ConfigError, PaadError
from paad_data.resources import load_json_schema, packaged_msg_definitions


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "paad_data", *args], capture_output=True, text=True, check=False
    )


def test_version_matches_package() -> None:
    result = _run("--version")
    assert result.returncode == 0
    assert result.stdout.strip() == f"paad-data {paad_data.__version__}"


def test_import_does_not_load_torch() -> None:
    code = (
        "import sys, paad_data, paad_data.config, paad_data.render\n"
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_cli_help_does_not_load_torch() -> None:
    code = (
        "import sys\nfrom paad_data.cli import main\n"
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_packaged_terrabot_definition() -> None:
    text = packaged_msg_definitions()["fpn_msgs/msg/Terrabot"]
    fields = [line.split() for line in text.splitlines() if line and not line.startswith("#")]
    assert fields == [
        ["Header", "header"],
        ["int8", "datalog_switch"],
        ["int8", "drive_mode"],
        ["int8", "robot_controller_selection"],
    ]


def test_schemas_are_valid_json_schema() -> None:
    import jsonschema

    for name in ("config.schema.json", "dataset.schema.json"):
        jsonschema.Draft202012Validator.check_schema(load_json_schema(name))


def test_config_toml_round_trip() -> None:
    config = ExtractConfig()
    assert ExtractConfig.from_dict(tomllib.loads(config_to_toml(config))) == config


def test_config_errors_are_gathered(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('[sampling]\nrate_hz = -1\nbogus = 1\n[camera]\nfocal_px = "a"\n')
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message
    assert "3 problem(s)" in message
    assert "rate_hz" in message and "bogus" in message and "focal_px" in message


def test_config_not_toml(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[sampling\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(path)


def test_a_config_that_is_no_text_file_is_named(tmp_path) -> None:
    folder = tmp_path / "configs"
    folder.mkdir()
    with pytest.raises(ConfigError, match=rf"^{folder} is a folder, not a config file; give a "
                                          "TOML file"):
        load_config(folder)
    binary = tmp_path / "run.bag"
    binary.write_bytes(b"#ROSBAG V2.0\n\x00\xb9\xff" * 10)
    with pytest.raises(ConfigError, match=rf"^{binary}: not a text file \(byte 14 is not "
                                          r"UTF-8\); give a TOML config file$"):
        load_config(binary)


@pytest.mark.parametrize(("toml", "crop", "height"), [
    ("[camera]\ncrop_top = 300\n", 300, 240),       # the default height_px
    ("[camera]\nheight_px = 100\n", 112, 100),      # the default crop_top
    ("[camera]\nheight_px = 120\ncrop_top = 120\n", 120, 120),
])
def test_crop_top_must_lie_inside_the_camera_view(tmp_path, toml, crop, height) -> None:
    path = tmp_path / "camera.toml"
    path.write_text(toml)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == (f"{path}: camera.crop_top {crop} must be below camera.height_px "
                               f"{height} (the path image is the camera view's rows from "
                               "crop_top down)")
    path.write_text("[camera]\nheight_px = 120\ncrop_top = 119\n")
    assert load_config(path).camera.crop_top == 119


def test_every_error_has_distinct_exit_code() -> None:
    def subclasses(cls: type) -> list[type]:
        out = []
        for sub in cls.__subclasses__():
            out += [sub, *subclasses(sub)]
        return out

    # A class that sets its own code has one no other class sets; a narrower class that
    # inherits its parent's (MissingRosError: a missing extra, 13) is the same kind.
    codes = [cls.exit_code for cls in subclasses(PaadError) if "exit_code" in vars(cls)]
    assert len(codes) == len(set(codes)) and len(codes) >= 14
    assert all(code not in (0, 1) for code in codes)
