"""Configuration: the typed views of the files in ``config/``, and the one loader that types them.

Every fact about a dataset, a sensor or the shipped models lives once, in a YAML file under
``config/``; this package only finds, reads and validates those files, one module by what they
are: :mod:`.files` (where ``config/`` is, reading a YAML file), :mod:`.sensors` (sensor profiles
and drivers), :mod:`.datasets` (class maps, normalisation, sweeps), :mod:`.models` (the shipped
family) and :mod:`.loader` (plain YAML values -> a frozen dataclass, for every source of
settings). The names below are the package's interface.
"""

from .datasets import ClassMap, DatasetConfig, Normalization, SweepConvention, dataset_config, dataset_names, input_limits
from .files import CONFIG_ENV, config_dir, load_yaml, share_candidates
from .models import ModelFamily, model_family
from .sensors import (
    INTENSITY_DTYPES,
    MISSING_RETURNS,
    RING_NUMBERINGS,
    DriverFacts,
    SensorProfile,
    driver,
    driver_facts,
    sensor_profile,
    sensor_profiles,
)

__all__ = [
    "CONFIG_ENV", "INTENSITY_DTYPES", "MISSING_RETURNS", "RING_NUMBERINGS", "ClassMap", "DatasetConfig", "DriverFacts",
    "ModelFamily", "Normalization", "SensorProfile", "SweepConvention", "config_dir", "dataset_config", "dataset_names",
    "driver", "driver_facts", "input_limits", "load_yaml", "model_family", "sensor_profile", "sensor_profiles",
    "share_candidates",
]
