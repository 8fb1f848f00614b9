"""The configuration: the pydantic schema (:mod:`.schema`) and its YAML edge (:mod:`.load`)."""

from slipbench.config.load import (
    apply_overrides,
    canonical_sha256,
    config_sha256,
    dump_yaml,
    format_validation_error,
    load_config,
    parse_config,
    read_yaml,
)
from slipbench.config.schema import CONTROLLER_NAMES, Config, Design, Robot

__all__ = [
    "CONTROLLER_NAMES",
    "Config",
    "Design",
    "Robot",
    "apply_overrides",
    "canonical_sha256",
    "config_sha256",
    "dump_yaml",
    "format_validation_error",
    "load_config",
    "parse_config",
    "read_yaml",
]
