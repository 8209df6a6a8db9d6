"""Mission configuration: frozen pydantic models with the paper's defaults, read from and
written to TOML.

A configuration file has one table per pipeline stage; every key is optional and defaults to
the paper's value (Section 4 and the method notes). An unknown table or key is an error that
names it and lists the allowed ones; every error is one line ``section.key: <rule>, got
<value>``. Stage names are checked against :mod:`swarmcov.registry`. See
``docs/configuration.md`` for every key.
"""

from .model import SHORT_KEYS, Config, canonical_key
from .resources import check_resources, estimate_memory, memory_limit
from .schema import (
    MAX_FIELD_WEIGHT,
    NOISE_FLOOR,
    ControllerConfig,
    DecisionConfig,
    EstimationConfig,
    FieldConfig,
    MetricsConfig,
    MissionConfig,
    NavigationConfig,
    Params,
    PartitionConfig,
    PlanningConfig,
    RobotsConfig,
    SensingConfig,
    WorldConfig,
)
from .toml import (
    apply_overrides,
    check_regular_file,
    parse_toml,
    parse_value,
    read_scenario,
    read_text,
    read_toml,
)

__all__ = [
    "Config",
    "WorldConfig",
    "FieldConfig",
    "SensingConfig",
    "RobotsConfig",
    "EstimationConfig",
    "PartitionConfig",
    "DecisionConfig",
    "PlanningConfig",
    "ControllerConfig",
    "NavigationConfig",
    "MetricsConfig",
    "MissionConfig",
    "Params",
    "NOISE_FLOOR",
    "MAX_FIELD_WEIGHT",
    "SHORT_KEYS",
    "canonical_key",
    "parse_toml",
    "read_scenario",
    "read_toml",
    "read_text",
    "check_regular_file",
    "parse_value",
    "apply_overrides",
    "estimate_memory",
    "check_resources",
    "memory_limit",
]
