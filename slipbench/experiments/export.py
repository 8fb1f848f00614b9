"""The export of ``slipbench export`` and :func:`slipbench.export_law`: the certified law of a
design written as C99, ROS 2 parameters or JSON (:mod:`slipbench.export`), from certified gains,
an artefact, or a config whose artefact is reused or synthesised first."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slipbench.config import Config, load_config, parse_config
from slipbench.config.load import yaml_mapping
from slipbench.design.gains import CertifiedGains
from slipbench.errors import UsageError
from slipbench.experiments.prepare import Prepared, prepare

__all__ = ["ExportResult", "export_law"]


@dataclass(frozen=True, eq=False)
class ExportResult:
    """What :func:`slipbench.api.export_law` wrote.

    Attributes
    ----------
    gains : CertifiedGains
        The exported design (its certificate passed).
    note : str
        How the gains were obtained when they were synthesised first (else empty).
    out_dir : Path
        The output directory.
    files : tuple of Path
        The files written, inside ``out_dir``.
    """

    gains: CertifiedGains
    note: str
    out_dir: Path
    files: tuple[Path, ...]


def export_law(
    source: CertifiedGains | Prepared | Config | Path | str,
    out_dir: Path | str | None = None,
    fmt: str = "c",
    *,
    precision: str = "double",
    prefix: str = "slipbench",
    node: str = "slipbench_controller",
    overrides: Mapping[str, Any] | Sequence[str] | None = None,
) -> ExportResult:
    """Export the certified law (42)-(44) as ``fmt``: ``"c"`` (C99, Makefile, CMake, test
    vectors; ``precision`` double or float, symbols prefixed ``prefix``), ``"ros2"``
    (parameters of node ``node``) or ``"json"`` (read by :func:`slipbench.load_law`).

    ``source`` is certified gains, an artefact (``.h5``, re-checked) or a config (with
    ``overrides``; its artefact is reused or synthesised first, as :func:`slipbench.compare`
    does).  ``out_dir`` defaults to ``out/<name>/export-<fmt>``; it is written atomically.  The
    options are checked first, then the source, then the staged output (an unwritable
    ``out_dir`` fails before any solve), and only then a config without a valid artefact is
    solved.  The config's ``simulation.estimator`` (an artefact's: the config it stores), when
    ``ekf`` or ``interval``, is exported beside the law in the same format
    (:func:`slipbench.export.estimatordata.estimator_data`).  Returns an
    :class:`~slipbench.ExportResult`.

    Examples
    --------
    >>> import slipbench
    >>> res = slipbench.export_law("configs/paper.yaml", "out/doc-export", "json")
    >>> [p.name for p in res.files]
    ['slipbench.json']
    """
    from slipbench.experiments.obtain import obtain_gains
    from slipbench.export.estimatordata import estimator_data
    from slipbench.export.formats import check_options
    from slipbench.export.formats import export_law as write_law
    from slipbench.export.lawdata import LawData
    from slipbench.io import staged_output

    options = {"precision": precision, "prefix": prefix, "node": node}
    check_options(fmt, **options)
    gains, prep, note = None, None, ""
    if isinstance(source, CertifiedGains):
        gains, name = source, source.config_name
    elif isinstance(source, str | Path) and Path(source).suffix in (".h5", ".hdf5"):
        if overrides:
            msg = "--set applies to a config, not to an artefact"
            raise UsageError(msg)
        gains = CertifiedGains.read(Path(source))
        name = gains.config_name or Path(source).stem
    else:
        path = str(source) if isinstance(source, str | Path) else None
        config = load_config(source, overrides) if path is not None else source
        prep = prepare(config, closed_loop=False, source=path)
        name = prep.name
    config = prep.config if prep is not None else _stored_config(gains)
    estimator = estimator_data(config) if config is not None else None
    out = Path(out_dir) if out_dir is not None else Path("out") / name / f"export-{fmt}"
    with staged_output(out) as stage:  # an unwritable out_dir fails here, before any solve
        if gains is None:
            gains, note = obtain_gains(prep)
        written = write_law(LawData.from_gains(gains), stage, fmt, estimator=estimator, **options)
    return ExportResult(gains, note, out, tuple(out / p.name for p in written))


def _stored_config(gains: CertifiedGains) -> Config | None:
    """The config an artefact stores (None when it stores none)."""
    if not gains.config_yaml:
        return None
    return parse_config(yaml_mapping(gains.config_yaml, "the artefact's config_yaml"))
