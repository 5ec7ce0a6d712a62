"""The sequences a training config names (``data.train``, ``data.val``), opened with their
dataset's adapter; a missing folder or a bad scan range is a ConfigError naming the config key."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..config import dataset_config
from ..datasets import ScanSequence
from ..datasets.registry import open_folder
from ..datasets.simulated import SimulatedSequence, parse_seed_range
from ..errors import DataError
from .train_config import CONFIG_ERROR_PREFIX, SequenceEntry, TrainingConfigError, check_sequence_entry, config_error


def open_sequences(
    dataset: str, root: str | Path, entries: Sequence[SequenceEntry], where: str = "data.train",
    sensor: str | None = None,
) -> list[ScanSequence]:
    """Sequences named in a config: ``"NN"``, ``{sequence: NN, scans: "A-B"}``, ``{split: name}``
    or ``{simulated: {seeds: "A-B", scans: K}}``; any entry may add ``repeat: R``.

    SemanticKITTI / SemanticPOSS read ``<root>/sequences/NN``; a split name expands to the
    sequences of ``config/datasets/<dataset>.yaml``. nuScenes takes ``{split: name, version: ...}``.
    ``simulated`` (SemanticKITTI only) is :class:`~fmvnet_core.datasets.simulated.SimulatedSequence`:
    K sweeps of each seed's simulated street (optional ``speed_mps``, ``yaw_rate``); the demo's
    seed is refused. ``repeat: R`` lists the entry's sequences R times (each copy augmented
    apart), to weigh a few real scans against many simulated ones. ``where`` names the config
    list, for error messages; ``sensor`` (a profile of config/sensors.yaml) is the simulated LiDAR.
    """
    root = Path(root)
    out: list[ScanSequence] = []
    for position, entry in enumerate(entries):
        here = f"{where}[{position}]"
        check_sequence_entry(dataset, entry, here)
        entry = {"sequence": entry} if isinstance(entry, str) else dict(entry)
        option = f"{here}.scans"
        repeat = int(entry.pop("repeat", 1))
        try:
            if "simulated" in entry:
                sim = dict(entry["simulated"])
                sequences: list[ScanSequence] = [SimulatedSequence(
                    parse_seed_range(sim["seeds"], f"{here}.simulated.seeds"), int(sim.get("scans", 1)),
                    float(sim.get("speed_mps", 8.0)), float(sim.get("yaw_rate", 0.0)), option=f"{here}.simulated",
                    sensor=sensor,
                )]
            elif dataset == "nuscenes":
                _check_root(root)
                version = entry.get("version", "v1.0-trainval")
                sequences = [open_folder(dataset, root, entry.get("scans"), option=option, version=version, split=entry.get("split"))]
            else:
                names = dataset_config(dataset).splits[entry["split"]] if "split" in entry else [str(entry["sequence"])]
                sequences = [open_folder(dataset, _sequence_folder(root, name, here), entry.get("scans"), option=option)
                             for name in names]
        except DataError as err:  # a scan range, seeds, a folder without scans: named as the config's key
            text = str(err)
            raise TrainingConfigError(f"{CONFIG_ERROR_PREFIX} {text if text.startswith(here) else f'{here}: {text}'}") from err
        out += sequences * repeat
    return out


def _relative(path: Path) -> str:
    return f"{path}" if path.is_absolute() else f"{path} (from {Path.cwd()})"


def _check_root(root: Path) -> None:
    if not root.is_dir():
        raise config_error("data.root", f"{_relative(root)} is not a folder; set data.root to the dataset's folder")


def _sequence_folder(root: Path, name: str, where: str) -> Path:
    """``<root>/sequences/<name>``, or a ConfigError naming the folder and the sequences there are."""
    _check_root(root)
    folder = root / "sequences" / name
    if not folder.is_dir():
        have = sorted(p.name for p in (root / "sequences").iterdir() if p.is_dir()) if (root / "sequences").is_dir() else []
        raise config_error(where, f"names sequence {name!r}, but there is no folder {_relative(folder)}; "
                           + (f"sequences there: {', '.join(have)}" if have else "check data.root"))
    return folder
