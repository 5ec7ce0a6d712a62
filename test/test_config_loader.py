"""The typed loader's ``Literal`` choices: what a file may say, what code may construct."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import pytest

from fmvnet_core.config.loader import load, require_literals
from fmvnet_core.errors import ConfigError


@dataclass(frozen=True)
class _Choices:
    mode: Literal["fast", "exact"] = "fast"
    level: Literal[1, 2] | None = None

    def __post_init__(self) -> None:
        require_literals(self, "x")


def test_a_literal_field_takes_its_choices_only():
    assert load(_Choices, {"mode": "exact", "level": 2}, "x") == _Choices("exact", 2)
    with pytest.raises(ConfigError, match="^x.mode must be one of fast, exact, got 'slow'$"):
        load(_Choices, {"mode": "slow"}, "x")
    # YAML's true equals 1 in Python, yet it is no choice of an integer Literal
    with pytest.raises(ConfigError, match="^x.level must be one of 1, 2 or null, got True$"):
        load(_Choices, {"level": True}, "x")


def test_an_instance_made_in_code_is_checked_too():
    with pytest.raises(ConfigError, match="^x.mode must be one of fast, exact, got 'slow'$"):
        dataclasses.replace(_Choices(), mode="slow")  # type: ignore[arg-type]
