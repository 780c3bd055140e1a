"""The type stubs of the Rust extension stay in step with it: mypy's stubtest checks every
signature (scripts/lint.sh); this checks what stubtest cannot, the stub-only EnvSettings."""

import ast
from pathlib import Path

import mckibben_env
from mckibben_env import EnvConfig

STUB = Path(mckibben_env.__file__).with_name("_core.pyi")


def test_env_settings_typed_dict_names_exactly_the_config_fields_in_order():
    tree = ast.parse(STUB.read_text())
    settings = next(node for node in tree.body if isinstance(node, ast.ClassDef) and node.name == "EnvSettings")
    stub_fields = [node.target.id for node in settings.body if isinstance(node, ast.AnnAssign)]
    assert stub_fields == [name for name, _ in EnvConfig.field_docs()]


def test_every_config_field_round_trips_through_to_dict():
    config = EnvConfig(target="sine", target_kwargs={"frequency": 1.5}, randomize=True, preview_steps=4)
    settings = config.to_dict()
    assert list(settings) == [name for name, _ in EnvConfig.field_docs()]
    assert EnvConfig(**settings) == config
