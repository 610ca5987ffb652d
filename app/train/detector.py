"""Train a detector on a YOLO-txt dataset: YOLOv5's recipe (SPEC section 3, paper section 5.3).

Per epoch: augmented square batches (:mod:`app.train.augment`: mosaic, scale/translate, HSV, flip), the YOLOv5
loss (:mod:`app.train.loss`), SGD with Nesterov momentum (or AdamW) on three parameter groups (weights with
weight decay; norm weights and biases without; a step per batch, where YOLOv5 accumulates 64 images, so weight
decay is scaled by batch / 64 to decay as much per image), gradient clipping at norm 10, an EMA of the weights
(:mod:`app.train.ema`), warm-up then cosine learning rate (:mod:`app.train.schedule`), AMP on CUDA. After
every epoch the EMA model is scored on the val split (AP50, AP50:95 at confidence 0.001, NMS IoU 0.6) and
written to ``out_dir``:

- ``last.pt``: the EMA model of the last epoch, in the project's checkpoint format (:mod:`app.detect.checkpoint`),
  loadable by :func:`app.detect.detector.load_detector`;
- ``best.pt``: the same for the epoch of best fitness (0.1 AP50 + 0.9 AP50:95, as YOLOv5);
- ``last_state.pt``: what resuming needs (raw and EMA weights, optimizer and AMP scaler state, epoch, history),
  plain tensors and numbers, so ``torch.load(weights_only=True)`` reads it;
- ``results.csv``: one row of losses and metrics per epoch.

Example::

    best = train_detector(Path("data/DATA.yaml"), "yolov5s-aifi", epochs=100, batch=16, img_size=640)
    best = train_detector(..., out_dir=run, resume=True)   # continue after an interruption
"""

from __future__ import annotations

import copy
import csv
import math
import pickle
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from itertools import islice
from pathlib import Path

import torch
from torch import nn
from tqdm import tqdm

from app.config import AugmentConfig, DetectorConfig, Hyper, LossGains, img_size_problem
from app.detect.architectures import ARCHITECTURES
from app.detect.backends import TorchBackend
from app.detect.checkpoint import checkpoint_from_model, save_checkpoint
from app.detect.classmap import ClassMap
from app.detect.detector import Detector, resolve_device  # one device check for the project
from app.detect.model import YoloV5, build_model
from app.errors import ConfigError, WeightsError
from app.train.augment import TrainingImages, collate
from app.train.datasets import YoloDataset, read_data_yaml
from app.train.ema import ModelEMA
from app.train.init import initialise_head_biases, load_matching_weights
from app.train.loss import YoloLoss
from app.train.schedule import Schedule
from app.train.validate import evaluate_detector

STATE_FILE = "last_state.pt"
NOMINAL_BATCH = 64
"""YOLOv5 tunes weight decay for 64 images per optimizer step; it is scaled by batch / 64 here."""
GRAD_CLIP_NORM = 10.0
VAL_CONF, VAL_IOU = 0.001, 0.6


@dataclass
class EpochRecord:
    """One row of results.csv: losses are the epoch's means (each times its gain)."""

    epoch: int
    box_loss: float
    obj_loss: float
    cls_loss: float
    lr: float
    precision: float
    recall: float
    ap50: float
    ap50_95: float
    seconds: float
    per_class_ap50: dict = field(default_factory=dict)


def make_optimizer(model: nn.Module, hyper: Hyper, batch: int) -> torch.optim.Optimizer:
    """Three groups: conv and linear weights (decayed), norm-layer weights, biases (tagged ``kind``)."""
    decayed, norms, biases = [], [], []
    for module in model.modules():
        for name, param in module.named_parameters(recurse=False):
            if name == "bias":
                biases.append(param)
            elif isinstance(module, (nn.BatchNorm2d, nn.LayerNorm)):
                norms.append(param)
            else:
                decayed.append(param)
    lr = hyper.base_lr
    optimizer: torch.optim.Optimizer
    if hyper.optimizer == "SGD":
        optimizer = torch.optim.SGD(biases, lr=lr, momentum=hyper.momentum, nesterov=True)
    elif hyper.optimizer == "AdamW":
        optimizer = torch.optim.AdamW(biases, lr=lr, betas=(hyper.momentum, 0.999), weight_decay=0.0)
    else:
        raise ConfigError(f"train: optimizer {hyper.optimizer!r} is not one of SGD, AdamW")
    optimizer.param_groups[0]["kind"] = "bias"
    optimizer.add_param_group(
        {"params": decayed, "weight_decay": hyper.weight_decay * batch / NOMINAL_BATCH, "kind": "weight"}
    )
    optimizer.add_param_group({"params": norms, "weight_decay": 0.0, "kind": "norm"})
    return optimizer


def validation_detector(
    model: YoloV5, class_names: tuple[str, ...], img_size: int, device: torch.device, batch: int
) -> Detector:
    """A :class:`Detector` on a fused copy of ``model`` with YOLOv5's validation thresholds."""
    config = DetectorConfig(
        conf_threshold=VAL_CONF, iou_threshold=VAL_IOU, img_size=img_size, batch_size=batch, device=str(device)
    )
    backend = TorchBackend(copy.deepcopy(model).float().eval(), device, channels_last=device.type == "cpu")
    return Detector(backend, ClassMap.identity(class_names), "", config)


def train_detector(
    data_yaml: Path,
    model: str = "yolov5s-aifi",
    weights: Path | None = None,
    epochs: int = 100,
    batch: int = 16,
    img_size: int = 640,
    device: str = "cpu",
    out_dir: Path = Path("runs/detector"),
    resume: bool = False,
    progress: bool = True,
    *,
    hyper: Hyper = Hyper(),
    augment: AugmentConfig = AugmentConfig(),
    gains: LossGains = LossGains(),
    workers: int = 0,
    seed: int = 0,
    close_mosaic: int = 0,
    max_batches: int | None = None,
) -> Path:
    """Train ``model`` (an architecture name) on ``data_yaml`` for ``epochs``; returns the path of best.pt.

    weights: starting checkpoint (ours or official YOLOv5; tensors that do not fit are skipped and reported,
    see :mod:`app.train.init`); None trains from scratch. resume: continue the run in ``out_dir`` from its
    last finished epoch (same model and classes; ``epochs`` may be raised). close_mosaic: train the last
    that many epochs without mosaic. max_batches: stop each epoch after that many batches (quick runs).
    """
    if problem := img_size_problem(img_size):
        raise ConfigError(f"--img-size: {img_size} {problem}")
    if model not in ARCHITECTURES:
        raise ConfigError(f"--model: unknown architecture {model!r}; known: {', '.join(ARCHITECTURES)}")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out: {out_dir} is a file, expected the folder of the run")
    done_before = [name for name in ("best.pt", "last.pt", STATE_FILE) if (out_dir / name).exists()]
    if done_before and not resume:
        raise ConfigError(
            f"--out: {out_dir} holds a run already ({', '.join(done_before)}): --resume continues it, another --out "
            "starts a new one"
        )
    dev = resolve_device(DetectorConfig(device=device))
    data = read_data_yaml(Path(data_yaml))
    names = data.names
    out_dir.mkdir(parents=True, exist_ok=True)
    train_set = YoloDataset(data, "train")
    torch.manual_seed(seed)
    net = build_model(model, len(names))
    state = _load_state(out_dir, model, names) if resume else None
    trained_from, init = "scratch", "head bias priors"
    if state is not None:
        net.load_state_dict(state["model"])
        trained_from, init = str(state["trained_from"]), str(state["init"])
    elif weights is not None:
        report = load_matching_weights(net, Path(weights))
        if report.loaded == 0:
            raise WeightsError(f"{weights}: no tensor fits {model} (is it another architecture?)")
        trained_from, init = Path(weights).name, report.summary()
        if progress:
            tqdm.write(f"init {init}")
    else:
        initialise_head_biases(net.head)
    if hyper.bn_momentum is not None:
        for module in net.modules():
            if isinstance(module, nn.BatchNorm2d):
                module.momentum = hyper.bn_momentum
    net = net.to(dev).train()
    ema = ModelEMA(net, hyper.ema_decay, hyper.ema_tau)
    optimizer = make_optimizer(net, hyper, batch)
    scaler = torch.amp.GradScaler("cuda", enabled=dev.type == "cuda")
    history: list[dict] = []
    start_epoch, best_fitness = 0, -1.0
    if state is not None:
        ema.model.load_state_dict(state["ema"])
        ema.updates = int(state["ema_updates"])
        optimizer.load_state_dict(state["optimizer"])
        scaler.load_state_dict(state["scaler"])
        start_epoch, best_fitness = int(state["epoch"]) + 1, float(state["best_fitness"])
        history = list(state["history"])

    images = TrainingImages(train_set, img_size, augment, seed)
    batches_per_epoch = math.ceil(len(train_set) / batch)
    if max_batches is not None:
        batches_per_epoch = min(max_batches, batches_per_epoch)
    warmup = max(
        round(hyper.warmup_epochs * batches_per_epoch), min(hyper.min_warmup_iters, epochs * batches_per_epoch // 4)
    )
    schedule = Schedule(
        hyper.base_lr, hyper.lrf, epochs, warmup, hyper.momentum, hyper.warmup_momentum, hyper.warmup_bias_lr
    )
    loss_fn = YoloLoss(net.head, img_size, gains)
    best_path, last_path = out_dir / "best.pt", out_dir / "last.pt"
    metadata: dict[str, str | int | float] = {
        "data": str(data.source),
        "trained_from": trained_from,
        "init": init,
        "epochs": epochs,
    }

    for epoch in range(start_epoch, epochs):
        started = time.time()
        net.train()
        if close_mosaic and epoch >= epochs - close_mosaic:
            images.config = AugmentConfig(**{**asdict(augment), "mosaic": 0.0})
        images.set_epoch(epoch)
        loader = torch.utils.data.DataLoader(
            images,
            batch_size=batch,
            shuffle=True,
            num_workers=workers,
            collate_fn=collate,
            drop_last=False,
            generator=torch.Generator().manual_seed(seed * 100003 + epoch),
        )
        mean, lr = _train_epoch(
            net,
            ema,
            optimizer,
            scaler,
            loss_fn,
            schedule,
            islice(loader, batches_per_epoch),
            epoch,
            batches_per_epoch,
            dev,
            f"epoch {epoch + 1}/{epochs}",
            progress,
        )
        result = evaluate_detector(
            validation_detector(ema.model, names, img_size, dev, batch), data, "val", batch, progress
        )
        m = result["mean"]
        fitness = 0.1 * m["ap50"] + 0.9 * m["ap50_95"]
        box_loss, obj_loss, cls_loss = (float(v) for v in mean)
        record = EpochRecord(
            epoch + 1,
            box_loss,
            obj_loss,
            cls_loss,
            lr,
            m["precision"],
            m["recall"],
            m["ap50"],
            m["ap50_95"],
            round(time.time() - started, 2),
            {n: c["ap50"] for n, c in result["classes"].items() if c["ap50"] is not None},
        )
        history.append(asdict(record))
        if progress:
            tqdm.write(
                f"epoch {epoch + 1}: P {m['precision']:.3f} R {m['recall']:.3f} AP50 {m['ap50']:.3f} "
                f"AP50:95 {m['ap50_95']:.3f}"
            )
        scores = {
            "epoch": epoch + 1,
            "ap50": round(m["ap50"], 5),
            "ap50_95": round(m["ap50_95"], 5),
            "precision": round(m["precision"], 5),
            "recall": round(m["recall"], 5),
        }
        save_checkpoint(checkpoint_from_model(ema.model, names, img_size, **metadata, **scores), last_path)
        if fitness > best_fitness:
            best_fitness = fitness
            save_checkpoint(checkpoint_from_model(ema.model, names, img_size, **metadata, **scores), best_path)
        _save_state(out_dir, net, ema, optimizer, scaler, epoch, best_fitness, history, model, names, metadata)
        _write_results(out_dir / "results.csv", history)
    if not best_path.is_file():
        raise WeightsError(f"{out_dir}: no epoch finished, so there is no best.pt")
    return best_path


def _train_epoch(
    net: YoloV5,
    ema: ModelEMA[YoloV5],
    optimizer: torch.optim.Optimizer,
    scaler: torch.amp.GradScaler,
    loss_fn: YoloLoss,
    schedule: Schedule,
    batches: Iterable[tuple[torch.Tensor, torch.Tensor]],
    epoch: int,
    batches_per_epoch: int,
    device: torch.device,
    title: str,
    progress: bool,
) -> tuple[torch.Tensor, float]:
    """One epoch over ``batches``: forward (autocast on CUDA), loss, backward, clip, step, EMA update.
    Returns the mean ``[box, obj, cls]`` losses and the last learning rate of the weights."""
    amp = device.type == "cuda"
    sums, seen, lr = torch.zeros(3), 0, 0.0
    bar = tqdm(batches, total=batches_per_epoch, desc=title, disable=not progress)
    for i, (images, targets) in enumerate(bar):
        lr = schedule.apply(optimizer, epoch, epoch * batches_per_epoch + i)
        x = images.to(device, non_blocking=True).float().div_(255.0)
        with torch.autocast(device.type, enabled=amp):
            loss, parts = loss_fn(net(x), targets.to(device))
        scaler.scale(loss).backward()
        scaler.unscale_(optimizer)
        nn.utils.clip_grad_norm_(net.parameters(), GRAD_CLIP_NORM)
        scaler.step(optimizer)
        scaler.update()
        optimizer.zero_grad(set_to_none=True)
        ema.update(net)
        sums += parts.cpu()
        seen += 1
        mean = sums / seen
        bar.set_postfix(
            box=f"{mean[0]:.4f}", obj=f"{mean[1]:.4f}", cls=f"{mean[2]:.4f}", inst=len(targets), lr=f"{lr:.2e}"
        )
    bar.close()
    return sums / max(seen, 1), lr


def _save_state(
    out_dir: Path,
    net: YoloV5,
    ema: ModelEMA[YoloV5],
    optimizer: torch.optim.Optimizer,
    scaler: torch.amp.GradScaler,
    epoch: int,
    best_fitness: float,
    history: list[dict],
    architecture: str,
    names: tuple[str, ...],
    metadata: dict,
) -> None:
    state = {
        "architecture": architecture,
        "class_names": list(names),
        "epoch": epoch,
        "best_fitness": best_fitness,
        "model": {k: v.detach().cpu() for k, v in net.state_dict().items()},
        "ema": {k: v.detach().cpu() for k, v in ema.model.state_dict().items()},
        "ema_updates": ema.updates,
        "optimizer": optimizer.state_dict(),
        "scaler": scaler.state_dict(),
        "history": history,
        "trained_from": metadata["trained_from"],
        "init": metadata["init"],
    }
    tmp = out_dir / (STATE_FILE + ".partial")
    torch.save(state, tmp)
    tmp.replace(out_dir / STATE_FILE)


def _load_state(out_dir: Path, architecture: str, names: tuple[str, ...]) -> dict:
    path = out_dir / STATE_FILE
    if not path.is_file():
        raise WeightsError(f"{path}: nothing to resume (no {STATE_FILE} in {out_dir})")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:  # torch's message is six lines of advice on trusting the file
        raise WeightsError(
            f"{path}: refused: it pickles Python objects, not only tensors and numbers "
            "(a training state this project writes never does)"
        ) from None
    except Exception as exc:  # truncated or foreign file
        first_line = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
        raise WeightsError(f"{path}: unreadable training state ({type(exc).__name__}: {first_line})") from None
    if not isinstance(state, dict):
        raise WeightsError(f"{path}: not a training state (a {type(state).__name__}, expected a dict)")
    if state.get("architecture") != architecture or tuple(state.get("class_names", ())) != tuple(names):
        raise WeightsError(
            f"{path}: run was {state.get('architecture')} with classes {state.get('class_names')}, "
            f"asked to resume as {architecture} with {list(names)}"
        )
    return state


def _write_results(path: Path, history: list[dict]) -> None:
    columns = [k for k in history[0] if k != "per_class_ap50"]
    classes = sorted({c for row in history for c in row["per_class_ap50"]})
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns + [f"ap50_{c}" for c in classes])
        for row in history:
            writer.writerow([row[k] for k in columns] + [row["per_class_ap50"].get(c, "") for c in classes])
