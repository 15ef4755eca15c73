"""The instance sets that ship with lavp-bench (``instances/`` of a source checkout, or the
installed package's ``lavp_bench/data/instances``) and the default sets and maps the experiments use."""

from __future__ import annotations

from pathlib import Path

from lavp_bench.model.errors import LavpError

REPO = Path(__file__).resolve().parents[2]


def shipped_instances() -> Path:
    """The instance sets that ship with lavp-bench: ``instances/`` of a source checkout, else the
    installed package's copy (``lavp_bench/data/instances``, via importlib.resources)."""
    if (REPO / "instances" / "city").is_dir():
        return REPO / "instances"
    from importlib.resources import files

    root = Path(str(files("lavp_bench") / "data" / "instances"))
    if not (root / "city").is_dir():
        raise LavpError(f"the shipped instance sets are missing (looked in {REPO / 'instances'} and {root}): "
                        "reinstall lavp-bench, or pass the instances explicitly (--map/--size-map, --instances, PATH)")
    return root


def _shipped(*parts: str) -> Path:
    try:
        return shipped_instances().joinpath(*parts)
    except LavpError:
        return (REPO / "instances").joinpath(*parts)  # named in the error the experiment raises on use


CITY_MAPS = _shipped("city", "maps")


#: Map of ``bench scale`` unless ``--map`` says otherwise (shipped in instances/city/maps).
DEFAULT_MAP = CITY_MAPS / "Berlin_1_256.map"


#: Map whose centred crops make the size sweep: Paris' centre is built up, so from 64 cells on most
#: spot pairs have no straight line and OMPL must plan (Berlin's centre is open up to 64 cells).
DEFAULT_SIZE_MAP = CITY_MAPS / "Paris_1_256.map"


DEFAULT_TSPPD = _shipped("tsppd-grubhub")


DEFAULT_CITY = _shipped("city")
