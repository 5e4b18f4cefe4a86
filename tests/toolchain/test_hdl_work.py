"""The HDL work folder (toolchain/hdl_work): a folder that cannot be made is an environment problem
(the CLI's exit 3), naming ``RESETFX_HDL_CACHE`` when the folder came from it."""
import pytest

from resetfx.core.errors import EnvironmentProblem
from resetfx.toolchain import hdl_work


def test_an_hdl_cache_that_cannot_be_made_is_an_environment_problem_naming_the_variable(tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(hdl_work.CACHE_ENV, str(blocker / "hdl"))
    with pytest.raises(EnvironmentProblem, match=rf"^{hdl_work.CACHE_ENV}=.*a_file/hdl: cannot make the HDL work folder"):
        hdl_work.work_folder(hdl_work.default_workdir())
    with pytest.raises(EnvironmentProblem, match=r"^cannot make the HDL work folder .*a_file/x"):
        hdl_work.work_folder(blocker / "x")             # a folder the caller chose: no variable named
