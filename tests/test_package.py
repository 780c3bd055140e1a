"""The package's shape: layers as subpackages, old module names kept with a deprecation
path, errors reported under the package's name."""

import importlib
import sys

import pytest

import mckibben_env


@pytest.mark.parametrize("old, new", sorted(mckibben_env._MOVED_MODULES.items()))
def test_a_moved_module_still_imports_under_its_old_name_with_a_deprecation_warning(old, new):
    if new.endswith("rllib"):
        pytest.importorskip("ray")  # Ray lives in its own environment (scripts/test_rllib.sh)
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=new):
        module = importlib.import_module(old)
    assert module is importlib.import_module(new)


def test_errors_report_the_package_as_their_module():
    for error in (mckibben_env.McKibbenError, mckibben_env.ParameterError, mckibben_env.TargetError):
        assert error.__module__ == "mckibben_env"
    with pytest.raises(mckibben_env.ParameterError) as raised:
        mckibben_env.EnvConfig(control_dt=-1.0)
    assert type(raised.value).__module__ == "mckibben_env"


def test_the_env_signature_lists_every_setting_with_its_default():
    import inspect

    parameters = inspect.signature(mckibben_env.McKibbenEnv).parameters
    names = [name for name, _ in mckibben_env.EnvConfig.field_docs()]
    assert list(parameters)[: 2 + len(names)] == ["config", "render_mode", *names]
    assert parameters["control_dt"].default == mckibben_env.EnvConfig().control_dt
