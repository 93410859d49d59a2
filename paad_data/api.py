"""The public Python API: the pipeline's steps as functions, the ones the CLI calls.

``extract``, ``split``, ``train`` and ``evaluate`` do what the commands of the same name
do, ``open_recording`` streams a recording's messages, ``load_model`` and ``predict`` run
a trained model. ``open_dataset`` (in ``paad_data.dataset``) reads what they write. Every
function takes paths as ``str`` or ``Path``, raises ``PaadError`` subclasses (one line,
naming the file, topic or value) and imports torch only where it trains or predicts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.config import ExtractConfig, load_config
from paad_data.errors import UsageError
from paad_data.project import dataset_location
from paad_data.recording import open_recording
from paad_data.storage.location import Location, as_location, is_url, redact
from paad_data.storage.session import Locations

if TYPE_CHECKING:
    import torch

    from paad_data.extraction.executors import Executor
    from paad_data.extraction.shard import ExtractResult
    from paad_data.model.evaluate import EvalResult
    from paad_data.model.network import PAAD
    from paad_data.model.train import Progress, TrainResult
    from paad_data.model.train_config import TrainConfig
    from paad_data.splitting import SplitResult

__all__ = ["evaluate", "extract", "load_model", "open_recording", "predict", "split", "train",
           "train_config"]

PathLike = str | Path
INTRINSICS = ("config", "camera-info")


def extract(
    recordings: PathLike | Sequence[PathLike],
    dataset: PathLike | None = None,
    config: ExtractConfig | PathLike | None = None,
    *,
    workers: int | None = None,
    executor: str | Executor = "local",
    scheduler: str | None = None,
    msg_dirs: Sequence[PathLike] = (),
    force: bool = False,
    intrinsics: str | None = None,
    progress: Callable[[Any], None] | None = None,
    on_cluster_status: Callable[[Any], None] | None = None,
) -> list[ExtractResult]:
    """Extract ``recordings`` (files, bag folders, or folders holding them) into
    ``dataset`` (default: ``paad.toml``'s, else ``./dataset``) and rebuild its index.

    ``config`` is an ``ExtractConfig`` or a TOML file (default: the built-in defaults);
    ``intrinsics`` ("config" or "camera-info") overrides its camera intrinsics source.
    ``executor`` is "local" (a process pool of ``workers``), "dask" (a Dask cluster at
    ``scheduler``, else a LocalCluster) or an ``Executor``. Returns one ``ExtractResult``
    per recording; recordings that fail raise ``IncompleteRunError`` after the others
    completed and the index was written.
    """
    from paad_data.extraction.executors import executor_for
    from paad_data.extraction.run import extract as run_extract

    if not isinstance(config, ExtractConfig):
        config = load_config(None if config is None else Path(config))
    if intrinsics is not None:
        if intrinsics not in INTRINSICS:
            raise UsageError(f"intrinsics {intrinsics!r}: use one of {', '.join(INTRINSICS)}")
        camera = dataclasses.replace(config.camera, intrinsics=intrinsics)  # type: ignore[arg-type]
        config = dataclasses.replace(config, camera=camera)
    items = [recordings] if isinstance(recordings, str | Path) else list(recordings)
    if not items:
        raise UsageError("no recording given: `paad-data extract RECORDING... [-o DATASET]`")
    if any(is_url(as_location(p)) for p in items):
        from paad_data.recording.remote import stage_limit_setting

        stage_limit_setting()  # a bad PAAD_STAGE_MAX_BYTES stops the run once, up front
    pool = executor if not isinstance(executor, str) else executor_for(
        executor, workers, scheduler, on_cluster_status)
    return run_extract([as_location(p) for p in items], dataset_location(_location(dataset)),
                       config, msg_dirs=[Path(d) for d in msg_dirs], workers=workers,
                       force=force, progress=progress, executor=pool)


def split(
    dataset: PathLike | None = None,
    *,
    test_days: Sequence[str] | None = None,
    test_count: int | None = None,
    val_days: Sequence[str] = (),
    tz: str = "UTC",
    balance: str = "paad",
    seed: int = 0,
    folds: bool = False,
    name: str = names.DEFAULT_SPLIT_NAME,
    splits_dir: PathLike | None = None,
) -> SplitResult:
    """Split ``dataset`` by recording day into ``DATASET/splits/NAME/{train,test,val}
    .parquet`` and ``summary.json``: no day in two splits; the training set balanced
    (``balance``: "paad", the reference's under-sampling of normals and mirrored copies of
    anomalies; "none"; or "weights"). Test days: ``test_days``, else the last
    ``test_count`` days (default 2; 1 with 2-3 days). ``folds``: leave-one-day-out, one
    folder per day. Returns where it wrote and each split's summary; read the split back
    with ``open_dataset(dataset).split(name)``."""
    from paad_data.splitting import Balance, SplitRequest, split_dataset

    try:
        chosen = Balance(balance)
    except ValueError:
        raise UsageError(f"balance {balance!r}: use "
                         f"{', '.join(b.value for b in Balance)}") from None
    with Locations() as where:  # a dataset URL: pulled, split, the new files pushed back
        local = where.dataset(dataset_location(_location(dataset)), write=True)
        request = SplitRequest(
            test_days=None if test_days is None else tuple(test_days), test_count=test_count,
            val_days=tuple(val_days), tz=tz, balance=chosen, seed=seed, folds=folds,
            name=name,
            splits_dir=None if splits_dir is None else where.output(as_location(splits_dir)),
        )
        result = split_dataset(local, request)
        where.commit()
    return result


def train_config(
    dataset: PathLike | None = None,
    split: PathLike | None = None,
    *,
    arch: str = "paad",
    recipe: str | None = None,
    device: str = "auto",
    seed: int = 0,
    modalities: Sequence[str] = ("camera", "lidar"),
    fusion: str = "attention",
    recon: bool = True,
    path_view: str = "camera",
    init_from: PathLike | None = None,
    backbone_weights: PathLike | None = None,
    freeze: bool | None = None,
    bn_frozen: bool | None = None,
    amp: bool = False,
    jitter: bool = True,
    workers: int | None = None,
    loader: str = "auto",
    shuffle: str = "uniform",
    cache_mb: int = 4096,
    cache: PathLike | None = None,
    locations: Locations | None = None,
    **overrides: Any,
) -> TrainConfig:
    """The training config ``paad-data train`` runs with these options: the ``recipe``
    (default: "paper" for the paad architecture, else "scratch") with ``overrides`` of its
    numbers (``epochs``, ``batch_size``, ``lr``, ``weight_decay``, ``alpha``) on top.
    ``split`` is the split folder (default ``DATASET/splits/default``).

    A dataset URL (``s3://...``) is pulled into a local copy (its committed shards): kept
    in ``cache`` (only what changed is downloaded next time), or held by ``locations``
    (a ``paad_data.storage.session.Locations``, whose exit removes it); the config names
    the copy."""
    from paad_data.model.device import place
    from paad_data.model.feed import LOADER_CHOICES
    from paad_data.model.network import ARCHS, FUSIONS, MODALITIES, PATH_VIEWS, ModelConfig
    from paad_data.model.stream import ORDERS
    from paad_data.model.train_config import RECIPES, TrainConfig, default_recipe

    _choose("arch", arch, ARCHS)
    recipe = recipe or default_recipe(arch)
    _choose("recipe", recipe, tuple(RECIPES))
    _choose("fusion", fusion, FUSIONS)
    _choose("path view", path_view, PATH_VIEWS)
    _choose("loader", loader, LOADER_CHOICES)
    _choose("shuffle", shuffle, ORDERS)
    place(device, "tiny" if arch == "tiny" else "resnet18")  # checks the device
    mods = tuple(modalities)
    if not mods or set(mods) - set(MODALITIES) or len(set(mods)) != len(mods):
        raise UsageError(f"modalities {','.join(mods)}: give camera, lidar or camera,lidar "
                         "(the path is always used)")
    unknown = set(overrides) - {"epochs", "batch_size", "lr", "weight_decay", "alpha"}
    if unknown:
        raise UsageError(f"train_config: unknown option(s) {', '.join(sorted(unknown))}")
    where_data = dataset_location(_location(dataset))
    if is_url(where_data) and cache is None and locations is None:
        raise UsageError(f"{redact(str(where_data))}: a dataset URL needs cache=DIR (the local "
                         "copy is kept there) or locations=Locations()")
    _check_weights(init_from, "--init-from", checkpoint=True)
    _check_weights(backbone_weights, "--backbone-weights", checkpoint=False)
    where = locations if locations is not None else Locations()
    data = where.dataset(where_data, cache=_path(cache))
    split_dir = data / names.SPLITS_DIR / names.DEFAULT_SPLIT_NAME
    if split is not None:
        split = _split_folder(as_location(split))
        split_dir = where.input(split)
        if split_dir.is_file():
            shown = where.shown(split)
            folder = shown.rstrip("/").rsplit("/", 1)[0] if "/" in shown else "."
            raise UsageError(f"--split {shown} is a file, not a split folder; give the folder "
                             f"holding {names.SPLIT_TRAIN}.parquet and {names.SPLIT_TEST}"
                             f".parquet, e.g. {folder}")
        if locations is None and is_url(as_location(split)) \
                and not split_dir.resolve().is_relative_to(data.resolve()):
            # A copy outside the dataset's would go with this throwaway Locations.
            raise UsageError(f"{redact(str(split))}: a split URL outside the dataset needs "
                             "locations=Locations() (it holds the copy while training)")
    config = TrainConfig.from_recipe(
        recipe, dataset=data.resolve(), split=split_dir.resolve(),
        model=ModelConfig(arch=arch, modalities=mods,  # type: ignore[arg-type]
                          fusion=fusion,  # type: ignore[arg-type]
                          recon=recon, path_view=path_view),  # type: ignore[arg-type]
        device=device, seed=seed, backbone_weights=_path(backbone_weights),
        init_from=_path(init_from), amp=amp, workers=workers, jitter=jitter, loader=loader,
        shuffle=shuffle, cache_mb=cache_mb,
        dataset_url=redact(str(where_data)) if is_url(where_data) else None,
    )
    config = dataclasses.replace(config, **{k: v for k, v in overrides.items() if v is not None})
    frozen: dict[str, Any] = {"freeze_backbone": freeze, "bn_frozen": bn_frozen}
    return dataclasses.replace(config, model=dataclasses.replace(
        config.model, **{k: v for k, v in frozen.items() if v is not None}))


def _split_folder(split: Location) -> Location:
    """A split's training file given for ``--split`` stands for its folder."""
    from paad_data.storage.location import basename, parent

    train_file = f"{names.SPLIT_TRAIN}.parquet"
    if is_url(split):
        return parent(str(split)) if basename(str(split)) == train_file else split
    local = Path(split)
    return local.parent if local.name == train_file and local.is_file() else split


def _check_weights(path: PathLike | None, option: str, *, checkpoint: bool) -> None:
    """A folder given for a weights file: named, with the checkpoints it holds."""
    from paad_data.paths import require_checkpoint, require_file

    if path is None or is_url(as_location(path)):
        return
    if checkpoint:
        require_checkpoint(Path(path), option=option)
    else:
        require_file(Path(path), "a weights file", option=option,
                     hint="give the .pth or .pt file of the weights")


def train(
    config: TrainConfig | None = None,
    output: PathLike | None = None,
    *,
    resume: PathLike | None = None,
    epochs: int | None = None,
    progress: Progress | None = None,
    figure_format: str = "png",
    locations: Locations | None = None,
) -> TrainResult:
    """Train PAAD as ``paad-data train`` does: ``config`` from ``train_config`` (default:
    its defaults), into the run folder ``output`` (default ``./runs/<date-time>``); or,
    with ``resume``, continue the run in that folder (to ``epochs``, if given). Writes
    best.pt, last.pt, metrics.csv, config.json and the learning curve. A URL for
    ``output`` or ``resume`` is written locally and uploaded as the run ends (by
    ``locations``, where given, when it closes)."""
    import contextlib

    from paad_data.model.train import default_run_dir, resume_config
    from paad_data.model.train import train as run_train
    from paad_data.viz.plot import check_format

    check_format(figure_format)
    with contextlib.ExitStack() as stack:
        where = locations if locations is not None else stack.enter_context(Locations())
        if resume is not None:
            if config is not None or output is not None:
                raise UsageError("train: give either resume or config/output, not both")
            run_dir = where.output(as_location(resume), pull=True)
            return run_train(_reattach(where, resume_config(run_dir, epochs)), run_dir,
                             progress, resume=True, figure_format=figure_format)
        config = config if config is not None else train_config()
        if epochs is not None:
            config = dataclasses.replace(config, epochs=epochs)
        run_dir = where.output(as_location(output)) if output is not None else default_run_dir()
        if (run_dir / "last.pt").exists():
            raise UsageError(f"{output or run_dir}: already holds a run; use --resume "
                             f"{output or run_dir} or another -o")
        return run_train(config, run_dir, progress, figure_format=figure_format)


def _reattach(where: Locations, config: TrainConfig) -> TrainConfig:
    """A resumed run trained from a URL: its dataset pulled again (the local copy it read
    went with its command), the split folder mapped into the new copy."""
    if config.dataset_url is None or config.dataset.is_dir():
        return config
    old, new = config.dataset, where.dataset(config.dataset_url)
    split = new / config.split.relative_to(old) if config.split.is_relative_to(old) \
        else config.split
    return dataclasses.replace(config, dataset=new.resolve(), split=split.resolve())


def evaluate(
    checkpoint: PathLike,
    split_file: PathLike,
    *,
    dataset: PathLike | None = None,
    output: PathLike | None = None,
    device: str = "auto",
    arch: str | None = None,
    figure_format: str = "png",
    locations: Locations | None = None,
) -> EvalResult:
    """Score ``split_file`` with ``checkpoint`` (a run's best.pt or last.pt, or the
    authors' trained PAAD file) over every (datapoint, step), as ``paad-data evaluate``
    does: F1 at 0.5 and PR-AUC overall and per day, predictions, PR curve and density.

    The dataset, unless given: the one the run trained on (its URL pulled, for a run
    trained from one), else the one holding the split file (``DATASET/splits/NAME/FILE``).
    URLs are pulled and the report uploaded by ``locations`` where given (when it closes:
    the result's paths name its local copy until then), else before this returns."""
    import contextlib

    from paad_data.model.evaluate import evaluate as run_evaluate
    from paad_data.paths import check_output, require_checkpoint, require_split_file
    from paad_data.storage.location import default_output
    from paad_data.viz.plot import check_format

    check_format(figure_format)
    checkpoint, split_file = as_location(checkpoint), as_location(split_file)
    split_name = str(split_file).rstrip("/").rsplit("/", 1)[-1]
    out = as_location(output) if output is not None else default_output(
        str(checkpoint), f"eval-{split_name}")
    if out is None and not is_url(checkpoint):  # RUN_DIR/eval-<split>, as model.evaluate
        out = Path(checkpoint).parent / f"eval-{Path(split_name).stem}"
    check_output(out, "-o")  # before anything is pulled or scored
    with contextlib.ExitStack() as stack:
        where = locations if locations is not None else stack.enter_context(Locations())
        weights = where.input(checkpoint)
        require_checkpoint(weights, shown=where.shown(checkpoint))
        split_local = where.input(split_file)
        require_split_file(split_local, shown=where.shown(split_file))
        data_dir = (where.dataset(as_location(dataset)) if dataset is not None
                    else _trained_on(where, weights, split_file))
        return run_evaluate(weights, split_local, dataset=data_dir,
                            out_dir=where.output(out) if out is not None else None,
                            device=device, figure_format=figure_format, arch=arch,
                            shown=where.shown)


def recorded_dataset(checkpoint: Path) -> tuple[str | None, Path | None]:
    """``(url, path)`` of the dataset a run's checkpoint was trained on: the URL where it
    was trained from one (else None), the local path it read (None for the authors'
    file, which records no dataset)."""
    from paad_data.errors import TrainingError
    from paad_data.model.checkpoint import read_checkpoint

    try:
        config = read_checkpoint(checkpoint).get("config")
    except TrainingError:
        return None, None  # the authors' file, or no checkpoint: evaluate says which
    if not isinstance(config, dict):
        return None, None
    url, path = config.get("dataset_url"), config.get("dataset")
    return (str(url) if url else None), (Path(path) if path else None)


def _trained_on(where: Locations, checkpoint: Path, split_file: Location) -> Path | None:
    """The dataset evaluate reads when none is given (None: the one the checkpoint
    records, left to ``model.evaluate``): the recorded URL pulled; where the recorded
    folder is gone, the dataset holding the split file."""
    from paad_data.storage.location import parent

    url, path = recorded_dataset(checkpoint)
    if url is not None:
        return where.dataset(url)
    if path is None or path.is_dir():
        return None
    if is_url(split_file):
        folder = parent(parent(str(split_file)))
        if folder.rstrip("/").rsplit("/", 1)[-1] == names.SPLITS_DIR:
            return where.dataset(parent(folder))
    else:
        local = Path(split_file).resolve()
        if local.parent.parent.name == names.SPLITS_DIR and \
                (local.parent.parent.parent / names.DATASET_META_FILE).is_file():
            return local.parent.parent.parent
    from paad_data.errors import DatasetError

    raise DatasetError(f"{where.shown(checkpoint)}: trained on {path}, which is gone, and "
                       f"{where.shown(split_file)} is not in a dataset's splits folder "
                       "(DATASET/splits/NAME/FILE): give --dataset")


def load_model(checkpoint: PathLike, device: str | torch.device = "cpu", *,
               arch: str | None = None) -> tuple[PAAD, TrainConfig]:
    """The trained PAAD network of ``checkpoint`` (in eval mode, on ``device``) and the
    config it was trained with. ``checkpoint`` is a run's best.pt or last.pt, or the
    authors' trained PAAD state dict."""
    from paad_data.model.checkpoint import load_checkpoint

    return load_checkpoint(Path(checkpoint), device, arch=arch)


def predict(model: PAAD, batch: Mapping[str, Any]) -> npt.NDArray[np.float32]:
    """Failure probabilities (B, 10) for a batch of raw arrays as the shards (and
    ``Dataset[i]``) hold them: ``path_image`` (B,128,320) uint8, ``image`` (B,240,320,3)
    uint8 RGB and ``lidar`` (B,1081) metres, stacked."""
    from paad_data.model.checkpoint import predict as run_predict

    return run_predict(model, batch)


def _path(value: PathLike | None) -> Path | None:
    return None if value is None else Path(value)


def _location(value: PathLike | None) -> Location | None:
    """A URL kept as text (``Path`` would fold its ``//``), a path as a Path."""
    return None if value is None else as_location(value)


def _choose(what: str, value: str, choices: Sequence[str]) -> None:
    if value not in choices:
        raise UsageError(f"{what} {value!r}: use {', '.join(choices)}")
