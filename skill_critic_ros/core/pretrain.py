"""Stage 1 training loop: fit the skill VAE and the skill prior to demonstration windows (ROS-free).

``pretrain(params)`` runs the whole stage from resolved ``pretrain`` parameters (schema ``SCHEMA``,
defaults in ``params/pretrain.yaml``): episode-level train/validation split, seeded window batches,
Adam/RAdam on the Sec. III-A objective, validation loss before training and after every epoch,
TensorBoard + CSV scalars, an atomic checkpoint after every epoch, a tqdm bar with loss and ETA.

Repeatability: the model initialisation, the split, the window order and the posterior noise all come
from ``seed`` (each from its own generator), so two runs with the same seed on CPU with the same thread
count produce bit-identical losses.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from skill_critic_ros.config import Param, ParamError
from skill_critic_ros.core.logger import MetricLogger
from skill_critic_ros.core.skills import (
    SkillLossWeights,
    SkillModel,
    SkillModelConfig,
    save_skill_checkpoint,
)
from skill_critic_ros.core.windows import WindowSampler, split_episodes

NODE_NAME = "pretrain"
CHECKPOINT_NAME = "skills.pt"

SCHEMA: tuple[Param, ...] = (
    Param("dataset", str, "demonstration HDF5 file (sim_bridge.dataset format)"),
    Param("output_dir", str, "run directory: checkpoint skills.pt, metrics.csv, TensorBoard events"),
    Param("seed", int, "seed of initialisation, split, window order and posterior noise", 0, 2**31 - 1),
    Param("H", int, "skill horizon: actions per skill window", 1, 1000),
    Param("nz", int, "skill latent size", 1, 256),
    Param("z_bound", float, "skill squash bound: z = z_bound * tanh(u / z_bound); 0 disables", 0.0, 100.0),
    Param("log_sigma_a", float, "log std of the action prior N(g(s,z,k), sigma_a) (pre-tanh)", -20.0, 2.0),
    Param("beta", float, "weight of KL(q(u|a) || N(0, I))", 0.0, 100.0),
    Param("prior_loss", str, "skill prior loss against the detached posterior", choices=("kl", "nll")),
    Param("prior_weight", float, "weight of the skill prior loss", 0.0, 100.0),
    Param("encoder_units", int, "LSTM units of the skill encoder", 1, 4096),
    Param("encoder_uses_states", bool, "feed the agent-centric state features to the encoder with the actions"),
    Param("decoder_layers", int, "hidden layers of the decoder g(s, z, k)", 1, 32),
    Param("decoder_units", int, "units per decoder hidden layer", 1, 4096),
    Param("prior_layers", int, "hidden layers of the skill prior p(u | s_0)", 1, 32),
    Param("prior_units", int, "units per skill prior hidden layer", 1, 4096),
    Param("activation", str, "hidden activation of decoder and prior", choices=("leaky_relu", "relu")),
    Param("features", str, "observation features the decoder and prior read", choices=("agent_centric", "all")),
    Param("optimizer", str, "optimiser", choices=("adam", "radam")),
    Param("lr", float, "learning rate", 1e-7, 1.0),
    Param("batch_size", int, "windows per gradient step", 1, 65536),
    Param("epochs", int, "training epochs", 1, 100000),
    Param("steps_per_epoch", int, "gradient steps per epoch; 0 = one full pass over the training windows", 0, 10**9),
    Param("val_fraction", float, "fraction of EPISODES held out for validation", 0.0, 0.5),
    Param("val_windows", int, "validation windows evaluated per epoch (a fixed subset)", 1, 10**9),
    Param("num_threads", int, "torch CPU threads", 1, 256),
    Param("progress", bool, "show a tqdm progress bar"),
)


def model_config_from_params(params: dict, spec) -> SkillModelConfig:
    """SkillModelConfig for ``spec`` from resolved pretrain parameters."""
    return SkillModelConfig.from_spec(
        spec,
        features=params["features"],
        H=params["H"],
        nz=params["nz"],
        z_bound=params["z_bound"] or None,
        log_sigma_a=params["log_sigma_a"],
        encoder_hidden=params["encoder_units"],
        encoder_uses_states=params["encoder_uses_states"],
        decoder_hidden=(params["decoder_units"],) * params["decoder_layers"],
        prior_hidden=(params["prior_units"],) * params["prior_layers"],
        activation=params["activation"],
    )


def loss_weights_from_params(params: dict) -> SkillLossWeights:
    return SkillLossWeights(beta=params["beta"], prior_weight=params["prior_weight"], prior_loss=params["prior_loss"])


def spec_for_dataset(dataset):
    """EnvSpec of the environment that recorded ``dataset`` (registry), checked against its obs labels."""
    from sim_bridge.registry import make_env

    name = dataset.meta.get("env_name")
    try:
        env = make_env(name)
    except (KeyError, FileNotFoundError, TypeError) as e:
        raise ValueError(f"dataset env '{name}' is not a registered task: {e}") from e
    spec = env.spec
    env.close()
    labels = tuple(dataset.meta.get("obs_labels", ()))
    if labels != tuple(spec.obs_labels):
        raise ValueError(f"dataset obs labels {list(labels)} differ from env '{name}' labels {list(spec.obs_labels)}")
    if dataset.meta.get("env_version") not in (None, spec.version):
        raise ValueError(f"dataset was recorded with env version {dataset.meta.get('env_version')!r}, "
                         f"the env is {spec.version!r}: re-collect the demonstrations")
    return spec


def make_optimizer(name: str, params, lr: float) -> torch.optim.Optimizer:
    if name == "adam":
        return torch.optim.Adam(params, lr=lr)
    if name == "radam":
        return torch.optim.RAdam(params, lr=lr)
    raise ValueError(f"unknown optimizer {name!r}")


@torch.no_grad()
def evaluate(model: SkillModel, sampler: WindowSampler, window_ids: np.ndarray, weights: SkillLossWeights,
             seed: int, batch_size: int = 1024) -> dict[str, float]:
    """Mean loss terms over fixed windows, posterior noise from a fixed seed (comparable across epochs)."""
    was_training = model.training
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    sums: dict[str, float] = {}
    n = 0
    for i in range(0, len(window_ids), batch_size):
        obs, act = sampler.gather(window_ids[i : i + batch_size])
        out = model.losses(obs, act, weights, gen)
        b = obs.shape[0]
        for k, v in out.items():
            sums[k] = sums.get(k, 0.0) + float(v) * b
        n += b
    model.train(was_training)
    return {k: v / max(n, 1) for k, v in sums.items()}


@dataclass
class PretrainResult:
    model: SkillModel
    checkpoint: Path
    history: list[dict] = field(default_factory=list)  # one row per epoch (epoch 0 = before training)
    train_windows: int = 0
    val_windows: int = 0
    seconds_per_epoch: float = math.nan
    windows_per_second: float = math.nan
    step_losses: list[float] = field(default_factory=list)  # training loss of every gradient step


def pretrain(params: dict, dataset=None, spec=None, log: bool = True) -> PretrainResult:
    """Run Stage 1 with resolved ``params``; ``dataset``/``spec`` default to loading ``params['dataset']``."""
    torch.set_num_threads(params["num_threads"])
    if dataset is None:
        from sim_bridge.dataset import load_dataset

        path = Path(params["dataset"])
        if not path.is_file():
            raise ParamError(f"parameter '{NODE_NAME}.dataset' = {str(path)!r}: file not found")
        dataset = load_dataset(path)
    if spec is None:
        spec = spec_for_dataset(dataset)
    seed = params["seed"]
    H = params["H"]

    # Model, optimiser, data (each seeded separately so that changing one does not move the others).
    torch.manual_seed(seed)
    cfg = model_config_from_params(params, spec)
    model = SkillModel(cfg)
    weights = loss_weights_from_params(params)
    opt = make_optimizer(params["optimizer"], model.parameters(), params["lr"])
    train_eps, val_eps = split_episodes(dataset.num_episodes, params["val_fraction"], seed)
    train = WindowSampler(dataset, H, train_eps, seed=seed + 1)
    if len(train) == 0:
        raise ValueError(f"no training windows: no training episode has at least H = {H} steps")
    val = WindowSampler(dataset, H, val_eps, seed=seed + 2) if len(val_eps) else None
    val_ids = np.sort(np.random.default_rng(seed + 3).permutation(len(val))[: params["val_windows"]]) if val else None
    noise = torch.Generator().manual_seed(seed + 4)

    out_dir = Path(params["output_dir"])
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path = out_dir / CHECKPOINT_NAME
    logger = MetricLogger(out_dir, tensorboard=log)
    logger.truncate_after(-1)  # a new run in this directory replaces the old CSV rows
    meta_base = {
        "dataset": str(params["dataset"]),
        "dataset_fingerprint": dataset.fingerprint() if hasattr(dataset, "fingerprint") else "",
        "env_spec": spec.to_dict(),
        "obs_labels": list(spec.obs_labels),
        "params": {k: v for k, v in params.items()},
        "train_episodes": [int(e) for e in train_eps],
        "val_episodes": [int(e) for e in val_eps],
    }

    result = PretrainResult(model=model, checkpoint=ckpt_path, train_windows=len(train),
                            val_windows=0 if val_ids is None else len(val_ids))

    def validate(epoch: int, step: int) -> dict:
        row: dict[str, Any] = {"epoch": epoch, "step": step}
        if val is not None:
            row.update({f"val/{k}": v for k, v in evaluate(model, val, val_ids, weights, seed + 5).items()})
        return row

    steps_per_epoch = train.num_batches(params["batch_size"], params["steps_per_epoch"] or None, drop_last=True)
    if params["steps_per_epoch"] > steps_per_epoch:  # more steps than one pass: sample with replacement
        steps_per_epoch = params["steps_per_epoch"]
    row0 = validate(0, 0)
    result.history.append(row0)
    logger.log(0, {k: v for k, v in row0.items() if k != "step"})

    from tqdm import tqdm

    bar = tqdm(total=params["epochs"] * steps_per_epoch, desc="pretrain", unit="step",
               disable=not params["progress"], dynamic_ncols=True)
    step, train_time, windows_seen = 0, 0.0, 0
    model.train()
    try:
        for epoch in range(1, params["epochs"] + 1):
            sums: dict[str, float] = {}
            t0 = time.perf_counter()
            for obs, act in _epoch_batches(train, params["batch_size"], steps_per_epoch):
                out = model.losses(obs, act, weights, noise)
                opt.zero_grad(set_to_none=True)
                out["total"].backward()
                opt.step()
                step += 1
                windows_seen += obs.shape[0]
                vals = {k: float(v.detach()) for k, v in out.items()}
                result.step_losses.append(vals["total"])
                for k, v in vals.items():
                    sums[k] = sums.get(k, 0.0) + v
                bar.update(1)
                if step % 20 == 0:
                    bar.set_postfix(loss=f"{vals['total']:.4f}", rec=f"{vals['rec']:.4f}", kl=f"{vals['kl']:.3f}")
            train_time += time.perf_counter() - t0
            row = validate(epoch, step)
            row.update({f"train/{k}": v / steps_per_epoch for k, v in sums.items()})
            row["windows_per_s"] = windows_seen / max(train_time, 1e-9)
            result.history.append(row)
            logger.log(step, {k: v for k, v in row.items() if k != "step"})
            logger.flush()
            if "val/vae" in row:
                bar.set_postfix(loss=f"{row['train/total']:.4f}", val_vae=f"{row['val/vae']:.4f}",
                                val_prior=f"{row['val/prior']:.4f}")
            save_skill_checkpoint(ckpt_path, model, {**meta_base, "epoch": epoch, "step": step,
                                                     "history": [dict(r) for r in result.history]})
    finally:
        bar.close()
        logger.close()
    result.seconds_per_epoch = train_time / params["epochs"]
    result.windows_per_second = windows_seen / max(train_time, 1e-9)
    model.eval()
    return result


def _epoch_batches(sampler: WindowSampler, batch_size: int, steps: int):
    """``steps`` full batches from consecutive shuffled passes over all windows."""
    done = 0
    while done < steps:
        for batch in sampler.epoch(batch_size, max_batches=steps - done, drop_last=True):
            yield batch
            done += 1
