"""One error hierarchy: every error fmvnet raises on purpose is an FmvnetError and keeps its stdlib class."""

from __future__ import annotations

import pytest

from fmvnet_core.data.bags import BagError
from fmvnet_core.errors import ConfigError, DataError, FmvnetError, check_odd_window, odd_window_problem
from fmvnet_core.inference.metadata import ModelError
from fmvnet_core.runtime.labeller import StartupError
from fmvnet_core.runtime.parameters import ParameterValueError
from fmvnet_core.runtime.scan_input import ScanRejected
from fmvnet_core.scan.pointcloud import CloudError
from fmvnet_ros.live import NodeProcessError


@pytest.mark.parametrize("error, stdlib", [
    (DataError, ValueError), (ConfigError, ValueError), (BagError, ValueError), (CloudError, ValueError),
    (ParameterValueError, ValueError), (ModelError, RuntimeError), (StartupError, RuntimeError),
    (NodeProcessError, RuntimeError), (ScanRejected, Exception),
])
def test_every_error_is_an_fmvnet_error_and_keeps_its_stdlib_class(error, stdlib):
    assert issubclass(error, FmvnetError) and issubclass(error, stdlib)


def test_cdr_and_export_errors_too():
    from fmvnet_core.inference.export import ExportError
    from fmvnet_core.scan.cdr import CdrError

    assert issubclass(CdrError, FmvnetError) and issubclass(CdrError, ValueError)
    assert issubclass(ExportError, FmvnetError) and issubclass(ExportError, RuntimeError)


def test_readers_data_error_is_the_same_class():
    from fmvnet_core.scan import readers

    assert readers.DataError is DataError


def test_the_odd_window_check():
    assert odd_window_problem(7, 1) is None and odd_window_problem(3, 3) is None
    assert odd_window_problem(4, 1) == "a positive odd number"
    assert odd_window_problem(1, 3) == "an odd number >= 3"
    with pytest.raises(ValueError, match="nla: window must be a positive odd number, got 0"):
        check_odd_window("nla", 0)
    check_odd_window("knni", 5, minimum=3)
