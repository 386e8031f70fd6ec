"""Public real-robot logs: fetched from pinned origins, checked by sha256, cached, imported.

Every file is downloaded (with :mod:`pooch`) from a ``raw.githubusercontent.com`` URL
pinned to a commit, and verified against the sha256 listed in
``shared/datasets/README.md``. Nothing here is committed to the project: the files
state no licence, so they are fetched and cited, never redistributed.

Setting :envvar:`INDOORLOC_DATA_DIR` points the project at a local copy laid out as
``<dir>/<dataset>/<file>`` (CI uses ``../shared/datasets``); the local files are
verified by the same sha256 and nothing is downloaded. Imported logs (the project's
own format, :mod:`indoorloc.logs`) are cached under :envvar:`INDOORLOC_CACHE_DIR`
(default: the user cache, ``pooch.os_cache("indoorloc")``).

The datasets' authors: Leung et al. 2011 (UTIAS MRCLAM), the University of Canterbury
ENMT482 course (TurtleBot logs, as kept by N. Walle), Moore & Stouch 2014
(robot_localization test bags), the UCSD ECE276A course (as kept by Y. Chen).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import pooch

from .logs import Log, read_log, write_log

__all__ = [
    "DATASETS",
    "LOGS",
    "DataFile",
    "Dataset",
    "available",
    "fetch",
    "fetch_file",
    "imported_log",
    "load_log",
]

DATA_DIR_ENV = "INDOORLOC_DATA_DIR"
CACHE_DIR_ENV = "INDOORLOC_CACHE_DIR"
RAW = "https://raw.githubusercontent.com"


@dataclass(frozen=True)
class DataFile:
    """One file of a dataset: its local name, sha256 and the pinned URL(s) it comes from.

    ``parts`` (URL, sha256, header lines to drop) is used instead of ``url`` when the
    origin holds the file in pieces that are concatenated after download.
    """

    name: str
    sha256: str
    url: str | None = None
    parts: tuple[tuple[str, str, int], ...] = ()


@dataclass(frozen=True)
class Dataset:
    name: str
    description: str
    files: tuple[DataFile, ...]
    citation: str
    origin: str


_MRCLAM = (
    f"{RAW}/ericguerrero/MUSI-lab-session-1/bdd68804c10fd1016da19913a8036d1d74cc812a"
    "/data/MRCLAM_Dataset4"
)
_ME469 = f"{RAW}/Mjenz/me469_hw2/9b930174d8fa2085b04fdecde934a411cb1e3ad2/ds0"
_ENMT = f"{RAW}/noahwalle/autonomous-robotics/3ef4849dbbb52324acacfe14899237048dca02bb/partB"
_RL = f"{RAW}/cra-ros-pkg/robot_localization/1cb953379378d13b3e0935ed73d0c7407bd80543/test"
_UCSD = f"{RAW}/yschen13/SLAM_ParticleFilter/daed3ccc7454d2f48d0aa7637e1075d90cc5f5be"


_UCSD_SHA256 = {
    "Encoders20.npz": "d4d8a64310856acb548c16a543491e572119fb8dec7b212bf19d65ba4aba4fcf",
    "Encoders21.npz": "079564660ed4188bc115793bc8ab75c18c7bc7340a14c4deb1d5f293f76a8196",
    "Encoders23.npz": "ad6c10c80dd4ef1eda4d22ebed0f73765ed9d9ac4a34426f2185a188fb822fe5",
    "Imu20.npz": "c6ccccc2653ee27d5c655a4762caed4f59e877ee5bcfecf355e2f660b47ee702",
    "Imu21.npz": "a6713a4d293add71367bb451e1511cbb8fbb668d66bc7053aab0983b7ec7f416",
    "Imu23.npz": "a94d22640145dbbc0ca974781a745702dacdaa77e9bd51431898941805f08ea4",
    "RobotConfiguration.pdf": "b151497bf94fd98999b4181cf6de64313403b37cbfd01fc45bcd9fe864fc411d",
}


def _plain(base: str, sha256_by_name: dict[str, str]) -> tuple[DataFile, ...]:
    return tuple(DataFile(n, h, f"{base}/{n}") for n, h in sha256_by_name.items())


DATASETS: dict[str, Dataset] = {
    d.name: d
    for d in (
        Dataset(
            "mrclam_dataset4_robot3",
            "UTIAS MRCLAM Dataset 4, Robot 3: commanded velocity, barcode sightings, Vicon",
            (
                DataFile(
                    "Robot3_Odometry.dat",
                    "1aa5399dfb951842c635274db4dcd43b42d89195ff854105dd05c793e40ef41f",
                    f"{_MRCLAM}/Robot3_Odometry.dat",
                ),
                DataFile(
                    "Robot3_Measurement.dat",
                    "93ce508c58cbca91eaa7f3b8b4838a2ada91cfd2fed7634c88e563f64249e9f0",
                    f"{_MRCLAM}/Robot3_Measurement.dat",
                ),
                DataFile(
                    "Landmark_Groundtruth.dat",
                    "c58702c0b55f38c69441a0fd9f7f2083eeb549eaf8cd80fb99ed02e4a3cd96b4",
                    f"{_MRCLAM}/Landmark_Groundtruth.dat",
                ),
                DataFile(
                    "Barcodes.dat",
                    "23d73abd72dc5ecef506ffe68b6bf7fb01582441e6dcb0f291a6fc9aaafe423b",
                    f"{_MRCLAM}/Barcodes.dat",
                ),
                # The Vicon track is published in two halves (ds0 is Dataset 4 Robot 3);
                # the second half's 4 header lines are dropped and the halves joined.
                DataFile(
                    "Robot3_Groundtruth.dat",
                    "9efd0f3e771193a0c7a08926aabf24b30bcadf5ec6a2d2be16af57b80b751417",
                    parts=(
                        (
                            f"{_ME469}/ds0_Groundtruth_training.dat",
                            "ca79af5f51ae7d3a9fc5a144262f3ba6ce62fb5377cfbde5a9cf010a8363c135",
                            0,
                        ),
                        (
                            f"{_ME469}/ds0_Groundtruth_validation.dat",
                            "aa9f75ffd5e124ba966a87f3a25d79e0c5157677c73bf8d769dee204e0a73d40",
                            4,
                        ),
                    ),
                ),
            ),
            "leung2011mrclam",
            "github ericguerrero/MUSI-lab-session-1 @ bdd6880 (data); "
            "github Mjenz/me469_hw2 @ 9b93017 (Vicon ground truth)",
        ),
        Dataset(
            "enmt482_turtlebot_beacons",
            "University of Canterbury ENMT482 TurtleBot: odometry, fiducial markers, SLAM pose",
            (
                DataFile(
                    "data.csv",
                    "409d1beacbe0949782208aa6b4bc43561cbec8d217bc3e2c6c15b798dc7ded41",
                    f"{_ENMT}/data.csv",
                ),
                DataFile(
                    "beacon_map.csv",
                    "c41439b010b1ba03b55327fbb7e0c5e234df22882abeb3ba43753d25421b481f",
                    f"{_ENMT}/beacon_map.csv",
                ),
            ),
            "enmt482data",
            "github noahwalle/autonomous-robotics @ 3ef4849, partB/",
        ),
        Dataset(
            "robot_localization_bags",
            "robot_localization test bags: Husky (test1) and Jackal (test2), odometry + IMU",
            (
                DataFile(
                    "test1.bag",
                    "fd759aa942a3ef549412ff724d15e7280a347a366996a012cf9079329ec28f4a",
                    f"{_RL}/test1.bag",
                ),
                DataFile(
                    "test2.bag",
                    "dfe8598a24e997c7a9646002552589e007ed7b92cf8e3fa70cac4d108e299ae7",
                    f"{_RL}/test2.bag",
                ),
            ),
            "moore2011rl",
            "github cra-ros-pkg/robot_localization @ 1cb9533, test/",
        ),
        Dataset(
            "ucsd_ece276a_encoders_imu",
            "UCSD ECE276A skid-steer robot: raw encoder counts (40 Hz) and IMU (100 Hz)",
            _plain(_UCSD, _UCSD_SHA256),
            "ucsd276a",
            "github yschen13/SLAM_ParticleFilter @ daed3cc",
        ),
    )
}


@dataclass(frozen=True)
class LogRecipe:
    """How one imported log is made: importer, dataset, options."""

    dataset: str
    importer: str
    options: tuple[tuple[str, object], ...] = ()
    files: tuple[str, ...] | None = None
    """The dataset's files this log needs (None: all)."""


LOGS: dict[str, LogRecipe] = {
    "mrclam-ds4-robot3": LogRecipe("mrclam_dataset4_robot3", "mrclam", (("robot", 3),)),
    "enmt482": LogRecipe("enmt482_turtlebot_beacons", "enmt482"),
    "rl-test1": LogRecipe(
        "robot_localization_bags", "rosbag", (("bag", "test1.bag"),), ("test1.bag",)
    ),
    "rl-test2": LogRecipe(
        "robot_localization_bags", "rosbag", (("bag", "test2.bag"),), ("test2.bag",)
    ),
    **{
        f"ucsd-{n}": LogRecipe(
            "ucsd_ece276a_encoders_imu",
            "ucsd",
            (("run", n),),
            (f"Encoders{n}.npz", f"Imu{n}.npz"),
        )
        for n in (20, 21, 23)
    },
}
"""Every dataset log the project imports, by the name the book and the tests use."""


def sha256(path: Path) -> str:
    return pooch.file_hash(str(path), alg="sha256")


def _cache_dir() -> Path:
    env = os.environ.get(CACHE_DIR_ENV)
    return Path(env) if env else Path(pooch.os_cache("indoorloc"))


def _local_dir() -> Path | None:
    env = os.environ.get(DATA_DIR_ENV)
    return Path(env) if env else None


def _dataset(name: str) -> Dataset:
    try:
        return DATASETS[name]
    except KeyError:
        raise KeyError(f"no dataset {name!r}; known: {', '.join(DATASETS)}") from None


def _file(dataset: Dataset, name: str) -> DataFile:
    for f in dataset.files:
        if f.name == name:
            return f
    raise KeyError(f"dataset {dataset.name!r} has no file {name!r}")


def _verified(path: Path, expected: str) -> Path:
    got = sha256(path)
    if got != expected:
        raise ValueError(f"{path}: sha256 {got} does not match the pinned {expected}")
    return path


def join_parts(pieces: list[tuple[Path, int]], out: Path) -> Path:
    """Concatenate text files, dropping ``skip`` leading lines of each (Vicon halves)."""
    with out.open("wb") as dst:
        for path, skip in pieces:
            lines = path.read_bytes().splitlines(keepends=True)
            dst.writelines(lines[skip:])
    return out


def fetch_file(dataset: str, name: str) -> Path:
    """Path of one verified file: the local copy if :envvar:`INDOORLOC_DATA_DIR` is set,
    else the cache (downloading from the pinned origin on first use)."""
    ds = _dataset(dataset)
    spec = _file(ds, name)
    local = _local_dir()
    if local is not None:
        path = local / dataset / name
        if not path.exists():
            raise FileNotFoundError(f"{path}: not found ({DATA_DIR_ENV}={local})")
        return _verified(path, spec.sha256)
    cache = _cache_dir() / "raw" / dataset
    target = cache / name
    if target.exists() and not spec.parts:
        return _verified(target, spec.sha256)
    if spec.url is not None:
        return _retrieve(spec.url, spec.sha256, cache, name)
    if not target.exists():
        pieces = [(_retrieve(url, h, cache / "parts", None), skip) for url, h, skip in spec.parts]
        partial = target.with_name(target.name + ".partial")
        join_parts(pieces, partial)
        partial.replace(target)  # never leave a half-joined file under the final name
    return _verified(target, spec.sha256)


def _retrieve(url: str, sha256_hex: str, path: Path, fname: str | None) -> Path:
    """pooch download, checked by sha256, with pooch's progress log kept off stderr
    (the book treats any stderr output as a failure)."""
    logger = pooch.get_logger()
    level = logger.level
    logger.setLevel("WARNING")
    try:
        return Path(pooch.retrieve(url, known_hash=f"sha256:{sha256_hex}", path=path, fname=fname))
    except OSError as exc:  # requests' errors are OSErrors too: offline, 404, timeout
        raise FileNotFoundError(
            f"{url}: download failed ({exc}); set {DATA_DIR_ENV} to a local copy"
        ) from None
    finally:
        logger.setLevel(level)


def fetch(dataset: str, files: tuple[str, ...] | None = None) -> Path:
    """Directory holding the (verified) files of ``dataset``, ready for an importer."""
    ds = _dataset(dataset)
    paths = [fetch_file(dataset, f.name) for f in ds.files if files is None or f.name in files]
    return paths[0].parent


def available(log_name: str) -> bool:
    """Whether ``log_name`` can be made without a download (local copy or cache)."""
    recipe = LOGS[log_name]
    ds = _dataset(recipe.dataset)
    names = recipe.files or tuple(f.name for f in ds.files)
    local = _local_dir()
    root = local / recipe.dataset if local is not None else _cache_dir() / "raw" / recipe.dataset
    return all((root / n).exists() for n in names)


def _importer_code_hash(fmt: str) -> str:
    """Hash of the importer's source, so that a changed importer re-imports its logs."""
    from .logs import importers

    module = importers.FORMATS[fmt][0]
    root = Path(importers.__file__).parent
    h = hashlib.sha256()
    for f in (root / "__init__.py", root / f"{module}.py"):
        h.update(f.read_bytes())
    return h.hexdigest()


def imported_log(log_name: str) -> Path:
    """Directory of ``log_name`` in the project's log format, imported once and cached.

    The cache is keyed by the inputs' sha256, the importer's options and its source
    code; a stale or half-written import is redone.
    """
    from .logs.importers import run_importer

    try:
        recipe = LOGS[log_name]
    except KeyError:
        raise KeyError(f"no dataset log {log_name!r}; known: {', '.join(LOGS)}") from None
    src = fetch(recipe.dataset, recipe.files)
    ds = _dataset(recipe.dataset)
    key = {
        "importer": recipe.importer,
        "code": _importer_code_hash(recipe.importer),
        "options": dict(recipe.options),
        "sha256": {
            f.name: f.sha256 for f in ds.files if recipe.files is None or f.name in recipe.files
        },
    }
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    out = _cache_dir() / "logs" / f"{log_name}-{digest}"
    stamp = out / ".complete"
    if stamp.exists():
        return out
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    log = run_importer(recipe.importer, src, **dict(recipe.options))
    source = log.meta.setdefault("source", {})
    source["dataset"] = recipe.dataset
    source.setdefault("citation", ds.citation)
    write_log(log, tmp)
    read_log(tmp)  # an importer's output passes the same checks as any log
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    stamp.write_text(json.dumps(key, sort_keys=True), encoding="utf-8")
    return out


def load_log(log_name: str) -> Log:
    """``log_name`` read as a :class:`~indoorloc.logs.Log` (imported and cached on first use)."""
    return read_log(imported_log(log_name))
