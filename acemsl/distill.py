"""A policy's image encoder distilled for a real camera (an extension, not in the paper).

``distill(model, out)`` keeps a trained policy whole (its LSTM, dense layers and action head) and
replaces its CNN with one that maps frames under the camera's and the room's randomisation
(``SimConfig.randomise``, at its training ranges by default) to the features the original CNN gives
the same view rendered clean. The policy then meets, under a changed camera, the features it
learned to search with; nothing of its search is retrained. It is feature distillation between
two renderings of one state (paired frames), a known recipe for invariance to appearance.

1. **Paired frames.** ``model`` flies its own room as it was trained (``acemsl.evaluate``'s
   episodes, at TDL ``tdl``); after every ``stride``-th decision a second world with the
   randomisation on is put in the same state (the drones' poses, the target, and a new appearance
   and camera draw with each new episode) and renders what each active drone sees, with the motion
   blur of its move during the decision. Pairs: (clean frame, randomised frame). With ``augment``
   (the default) the randomised world draws the room's appearance only and the camera's effects
   are drawn afresh for every mini-batch (with each frame's own motion), so that no two epochs
   show a frame through the same camera; the held-out frames get one fixed draw. With
   ``fresh_appearance`` (the default) the room's appearance is drawn afresh for every rendered
   decision, not once per episode, so that the pairs show as many looks of the room as decisions.
2. **Features.** The original CNN's features of the clean frames are the targets. A copy of the
   CNN (or, with ``student_init``, an encoder file such as ``acemsl pretrain-encoder --randomise`` writes) is trained (Adam, ``epochs`` passes, mini-batches of ``batch``) on the first 80 % of the
   episodes to give them for the randomised frames and for the clean ones (mean squared error,
   both halves weighted alike); the other 20 % are held out.
3. **The policy.** The original policy with the distilled CNN (the critic's too) is written as
   ``OUT/STAGE/final.pt`` in the training format (``acemsl eval``, ``acemsl robustness``,
   ``acemsl export`` take it), with ``OUT/distill.json``: the held-out feature error, as a share of
   the clean features' variance, of the original CNN and of the distilled one on the randomised
   frames (and of the distilled one on the clean frames, which should stay near 0).

Options (extensions of the recipe): ``input_norm`` "channel" gives the distilled CNN a first step that
standardises each frame's colour channels (``NetworkConfig.input_norm``; the copied CNN's first layer
folded so that it starts near the original's output), "both" a first layer that reads the frame as
rendered and standardised (the new channels' weights start at 0: exactly the original's output);
"none" keeps the policy's own (a policy that standardises already takes only its own mode);
``random_conv`` shows that share of every mini-batch's randomised frames through a random 3x3
colour-mixing convolution of its own (:func:`random_conv`); ``overlay`` blends that share with a random
procedural pattern (:func:`random_overlay`).

An interrupted run resumes: the pairs are drawn again from the same seeds (the same frames), and
training continues after the last epoch saved in ``OUT/distill/epoch.pt`` (a larger ``epochs`` trains
on from there; other settings are refused for that ``OUT``).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from acemsl.config import ConfigError, DistillConfig

__all__ = ["DistillConfig", "paired_frames", "distill", "random_conv", "random_overlay", "overlay_patterns", "channel_stats", "features", "feature_error"]


def paired_frames(model, dc: DistillConfig, drones: int, log=print, room: str = "5x5x3", t_max: int = 1000) -> dict[str, np.ndarray]:
    """Fly ``model`` (a file) clean in ``room`` (episodes of at most ``t_max`` decisions; the distillation
    passes its stage's) and render every visited state clean and randomised (see the
    module docstring) -> ``clean``, ``randomised`` uint8 ``[M, 3, S, S]``, ``episode`` ``[M]``
    (which of the model's episodes, for the held-out split), ``motion`` ``[M, 2]`` (each camera's
    image-plane velocity during the decision, px/s: :func:`acemsl.sim.camera_effects.image_motion`).
    With ``dc.augment`` the randomised frames carry the room's appearance only (the camera's effects
    are drawn at training time: :func:`camera_augment`)."""
    from acemsl.config import SimConfig, validate
    from acemsl.env.cts import CTSVecEnv
    from acemsl.sim.camera import TELLO_FOVY_DEG
    from acemsl.evaluate import evaluate_cell, load_eval_policy, one_torch_thread

    policy = load_eval_policy(model, seed=dc.seed)
    state: dict = {}
    clean, rand, episode, motion = [], [], [], []
    randomise = dict(dc.randomise)
    if dc.augment:  # the camera's effects come at training time, drawn afresh for every mini-batch
        randomise.pop("camera", None)

    def on_step(env, info):
        w = env.world
        if "rand" not in state:
            sim = validate(SimConfig, {**env.cfg.sim.model_dump(), "randomise": randomise})
            r = CTSVecEnv(env.cfg.model_copy(update={"sim": sim}), seed=dc.seed + 1)
            r.reset(seed=dc.seed + 1)
            state.update(rand=r, target=np.full((env.E, 3), np.nan), count=np.zeros(env.E, np.int64),
                         ep=np.zeros(env.E, np.int64), step=0, pose=None)
        r, s = state["rand"], state
        tp = np.asarray(w.target_pos)
        new = np.flatnonzero(~np.all(np.isclose(tp, s["target"]), axis=1))
        if len(new):  # a new episode: a new appearance and camera draw, the clean world's target
            r.reset_envs(new)
            for e in new:
                r.world.set_target(int(e), tp[e], float(w.target_yaw[e]), float(w.target_edge[e]), int(w.target_spot[e]))
            s["target"][new] = tp[new]
            s["ep"][new] = s["count"][new]
            s["count"][new] += 1
        before = s["pose"]  # the drones' poses at the last decision (None at the first)
        now = (np.asarray(w.drone_pos).copy(), np.asarray(w.drone_quat).copy())
        if before is None:
            before = now
        elif len(new):  # no motion blur from the jump to a new episode's start
            before[0][new], before[1][new] = now[0][new], now[1][new]
        s["pose"] = now
        s["step"] += 1
        if s["step"] % dc.stride:
            return
        r.world.place_drones(now[0], np.asarray(w.drone_yaw))  # only where a frame is rendered
        ids = np.arange(env.E)
        if dc.fresh_appearance and r.world.appearance is not None:  # a new look of the room for every pair
            r.world.appearance.draw(r.world.rng, ids)
            r.world.appearance.apply(r.world.models, ids)
        views = r.world.render(channels_first=True)["rgb"]
        frames = r._frames(views, ids, before)
        act = np.asarray(w.active)
        e, n = np.nonzero(act)
        clean.append(np.asarray(env._images)[e, n])
        rand.append(frames[e, n])
        episode.append(s["ep"][e] * env.E + e)
        motion.append(image_motion(before[0], before[1], now[0], now[1], env.decision_dt, focal, blur_depth)[e, n])

    from acemsl.sim.camera_effects import focal_px, image_motion

    camera = SimConfig(randomise=dict(dc.randomise)).randomise.camera
    focal, blur_depth = focal_px(policy.image_size, TELLO_FOVY_DEG), camera.blur_depth
    t0 = time.time()
    with one_torch_thread():
        evaluate_cell(policy, dc.tdl, drones, room, dc.episodes, dc.seed, dc.n_envs, t_max, on_step=on_step,
                      sim={"layout_seed": dc.layout_seed})
    if "rand" in state:
        state["rand"].close()
    if not clean:
        raise RuntimeError("distill: the model's episodes gave no frames")
    out = {"clean": np.concatenate(clean), "randomised": np.concatenate(rand), "episode": np.concatenate(episode),
           "motion": np.concatenate(motion).astype(np.float32)}
    log(f"{len(out['clean'])} paired frames from {dc.episodes} episodes in {time.time() - t0:.0f} s")
    return out


def camera_augment(dc: DistillConfig, size: int, batch: int, seed):
    """``f(frames [B, 3, S, S], motion [B, 2]) -> frames`` through the camera's effects of
    ``dc.randomise`` (their training ranges by default), a fresh draw of every effect per call
    (``seed``: the draws' stream); None when the camera is not randomised or ``dc.augment`` is off."""
    from acemsl.config import SimConfig
    from acemsl.sim.camera_effects import CameraEffects

    cam = SimConfig(randomise=dict(dc.randomise)).randomise.camera
    if not (dc.augment and cam.enabled):
        return None
    if cam.render_scale > 1:
        raise ConfigError("distill: --augment renders the policy's size; a camera with render_scale > 1 needs --no-augment")
    fx = CameraEffects(cam, batch, 1, size, rng=np.random.default_rng(seed))

    def apply(frames: np.ndarray, motion: np.ndarray) -> np.ndarray:
        k = len(frames)
        fx.draw(np.arange(k))
        return fx.apply(frames[:, None], np.arange(k), motion[:, None] if fx.needs_motion else None)[:, 0]

    return apply


def distill_command(model, dc: DistillConfig, method: str, preset: str, stage: str, overrides) -> str:
    """The ``acemsl distill-encoder`` command that repeats a distillation (into ``OUT``)."""
    d = DistillConfig()
    rand = dict(dc.randomise)
    args = [f"--{k.replace('_', '-')} {getattr(dc, k)}" for k in ("episodes", "stride", "tdl", "epochs", "batch", "learning_rate",
                                                                  "input_norm", "random_conv", "overlay", "layout_seed", "n_envs", "seed")
            if getattr(dc, k) != getattr(d, k) or k in ("episodes", "epochs", "learning_rate", "seed")]
    args += [f"--{k} {rand.get(k, 'off')}" for k in ("camera", "appearance") if rand.get(k, "off") != dict(d.randomise)[k]]
    args += ["--no-augment"] * (not dc.augment) + ["--appearance-per-episode"] * (not dc.fresh_appearance)
    args += [f"--student-init {dc.student_init}"] * bool(dc.student_init)
    head = [f"acemsl distill-encoder {model} --out OUT"] + [f"--method {method}"] * (method != "acemsl")
    head += [f"--preset {preset}"] * (preset != "cpu") + [f"--stage {stage}"] + [f"--set {o}" for o in overrides or []]
    return " ".join(head + args)


def random_conv(x: torch.Tensor, share: float, gen: torch.Generator) -> torch.Tensor:
    """``x`` (float ``[B, 3, S, S]``) with a share ``share`` of its frames (chosen at random) passed through
    a random 3x3 convolution of their own (3 -> 3 channels, Xavier-normal weights, no bias, the size
    kept; Lee et al. 2020): a new mix of the colours and of their neighbourhoods for every frame."""
    b = len(x)
    pick = torch.rand(b, generator=gen) < share
    k = int(pick.sum())
    if not k:
        return x
    w = torch.randn(3 * k, 3, 3, 3, generator=gen) * (2.0 / (27 + 27)) ** 0.5
    y = torch.nn.functional.conv2d(x[pick].reshape(1, 3 * k, *x.shape[2:]), w, padding=1, groups=k)
    out = x.clone()
    out[pick] = y.reshape(k, 3, *x.shape[2:])
    return out


def overlay_patterns(n: int, size: int, gen: torch.Generator) -> torch.Tensor:
    """``n`` random patterns ``[n, 3, size, size]`` in [0, 1]: coloured noise summed over scales of 4 to 32
    cells across the frame (bilinear, each scale and channel with a random weight), stretched to [0, 1]."""
    pattern = torch.zeros(n, 3, size, size)
    for cells in (4, 8, 16, 32):
        noise = torch.rand(n, 3, cells, cells, generator=gen) * torch.rand(n, 3, 1, 1, generator=gen)
        pattern += torch.nn.functional.interpolate(noise, size=(size, size), mode="bilinear", align_corners=False)
    lo = pattern.amin(dim=(1, 2, 3), keepdim=True)
    return (pattern - lo) / (pattern.amax(dim=(1, 2, 3), keepdim=True) - lo + 1e-6)


def random_overlay(x: torch.Tensor, share: float, gen: torch.Generator, bank: torch.Tensor | None = None,
                   weight: float = 0.5) -> torch.Tensor:
    """``x`` (float ``[B, 3, S, S]``, [0, 1]) with a share ``share`` of its frames blended, each with a weight
    drawn in [0, ``weight``], with a random pattern (:func:`overlay_patterns`; drawn from ``bank`` when
    given): textures and clutter the room never shows, over the whole frame ("random overlay")."""
    b, _, size, _ = x.shape
    pick = torch.rand(b, generator=gen) < share
    k = int(pick.sum())
    if not k:
        return x
    pattern = overlay_patterns(k, size, gen) if bank is None else bank[torch.randint(len(bank), (k,), generator=gen)]
    a = torch.rand(k, 1, 1, 1, generator=gen) * weight
    out = x.clone()
    out[pick] = (1 - a) * x[pick] + a * pattern
    return out


def channel_stats(images: np.ndarray, sample: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """The mean over (up to ``sample``, evenly spaced) frames of each frame's per-channel mean and of its
    standard deviation as :func:`acemsl.nn.standardise_channels` divides by ([0, 1] scale)."""
    from acemsl.nn import INPUT_NORM_FLOOR

    x = images[:: max(1, len(images) // sample)].astype(np.float32) / 255.0
    mean = x.mean(axis=(2, 3))
    std = np.sqrt(x.var(axis=(2, 3)) + INPUT_NORM_FLOOR**2)
    return mean.mean(0), std.mean(0)


def features(cnn, images: np.ndarray, batch: int = 512) -> torch.Tensor:
    """``cnn``'s features of ``images`` (uint8 ``[M, 3, S, S]``), in batches of ``batch``, without gradients."""
    with torch.no_grad():
        return torch.cat([cnn(torch.from_numpy(images[i:i + batch])) for i in range(0, len(images), batch)])


def feature_error(pred: torch.Tensor, target: torch.Tensor) -> float:
    """Mean squared error as a share of the target features' variance (0: exact; 1: no better than their mean)."""
    return float(((pred - target) ** 2).sum() / ((target - target.mean(0)) ** 2).sum())


def distill(model: str | Path, out: str | Path, dc: DistillConfig | None = None, method: str = "acemsl",
            preset: str = "cpu", stage: str | None = None, overrides: list[str] | None = None, log=print) -> Path:
    """Distil ``model``'s encoder (see the module docstring); returns ``OUT/STAGE/final.pt``."""
    from acemsl.checkpoint import CKPT_FORMAT, atomic_write, load_checkpoint, save_checkpoint
    from acemsl.trainer import stage_network

    dc = dc or DistillConfig()
    out = Path(out)
    cfg, st, env_cfg, net, _ = stage_network(method, preset, dc.seed, overrides, stage, model)
    stage = st.name
    net.eval()
    drones = env_cfg.sim.n_drones
    torch.manual_seed(dc.seed)
    teacher = net.pi_encoder
    if teacher.input_norm != "none" and dc.input_norm not in ("none", teacher.input_norm):  # "none": keep the policy's
        raise ConfigError(f"distill.input_norm: the policy's CNN has input_norm {teacher.input_norm!r}; "
                          f"give --input-norm {teacher.input_norm} or leave it out")
    student = type(teacher)(env_cfg.sim.image_size, cfg.net.hidden_units, teacher.input_norm)
    if dc.student_init:  # e.g. an encoder pretrained on randomised frames (acemsl pretrain-encoder --randomise)
        from acemsl.checkpoint import load_encoder

        student.load_state_dict(load_encoder(dc.student_init, env_cfg.sim.image_size, cfg.net.hidden_units, "distill.student_init"))
    else:
        student.load_state_dict(teacher.state_dict())
    pairs = paired_frames(model, dc, drones, log, env_cfg.sim.room, env_cfg.t_max)
    if dc.input_norm == "channel" and student.input_norm != "channel":  # the same output on a typical clean frame
        student.fold_standardisation(*channel_stats(pairs["clean"]))
    elif dc.input_norm == "both" and student.input_norm != "both":  # the same output on every frame
        student.widen_to_both()
    ep = pairs["episode"]
    held = np.isin(ep, np.unique(ep)[int(0.8 * len(np.unique(ep))):])
    target = features(teacher, pairs["clean"])
    opt = torch.optim.Adam(student.parameters(), lr=dc.learning_rate)
    work = out / "distill"
    work.mkdir(parents=True, exist_ok=True)
    if Path(model).suffix == ".onnx":  # the start's lineage as it is now (the file may be replaced by what this makes)
        from acemsl.checkpoint import ONNX_LINEAGE, onnx_lineage

        rec = out / st.name / ONNX_LINEAGE
        if not rec.exists():
            rec.parent.mkdir(parents=True, exist_ok=True)
            text = json.dumps(onnx_lineage(model), indent=1).encode()
            atomic_write(rec, lambda f: f.write(text))
    record = {**asdict(dc), "model": str(model), "method": method, "preset": preset, "stage": stage,
              "overrides": list(overrides or [])}
    same = json.dumps({k: v for k, v in record.items() if k != "epochs"}, sort_keys=True)  # more epochs may follow
    start = 0
    if (work / "epoch.pt").exists():
        d = torch.load(work / "epoch.pt", map_location="cpu", weights_only=True)
        if d["record"] != same:
            raise ConfigError(f"{work}: holds the work of a distillation with other arguments; give another --out")
        student.load_state_dict(d["student"])
        opt.load_state_dict(d["opt"])
        start = int(d["epoch"]) + 1
        log(f"resumed after epoch {start - 1}")
    train = np.flatnonzero(~held)
    size = env_cfg.sim.image_size
    h = np.flatnonzero(held)
    shown = pairs["randomised"][h]  # the held-out frames, with one fixed draw of the camera's effects
    if (augment := camera_augment(dc, size, 512, [dc.seed, 2])) is not None:
        for i in range(0, len(h), 512):
            shown[i:i + 512] = augment(shown[i:i + 512], pairs["motion"][h[i:i + 512]])
    for epoch in range(start, dc.epochs):
        erng = np.random.default_rng([dc.seed, epoch])  # the same batches with or without a resume
        order = erng.permutation(train)
        batch_fx = camera_augment(dc, size, dc.batch, [dc.seed, 3, epoch])
        gen = torch.Generator().manual_seed(int(erng.integers(2**62)))
        bank = overlay_patterns(4096, size, gen) if dc.overlay else None  # fresh patterns every epoch
        student.train()
        total, t0 = 0.0, time.time()
        for i in range(0, len(order) - dc.batch + 1, dc.batch):
            b = order[i:i + dc.batch]
            seen = pairs["randomised"][b] if batch_fx is None else batch_fx(pairs["randomised"][b], pairs["motion"][b])
            x = torch.from_numpy(np.concatenate([seen, pairs["clean"][b]]))
            if dc.random_conv or dc.overlay:
                x = x.float() * (1.0 / 255.0)
                if dc.overlay:
                    x[:len(b)] = random_overlay(x[:len(b)], dc.overlay, gen, bank)
                if dc.random_conv:
                    x[:len(b)] = random_conv(x[:len(b)], dc.random_conv, gen)
            loss = ((student(x) - torch.cat([target[b], target[b]])) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(b)
        student.eval()
        log(f"epoch {epoch}: loss {total / max(len(order), 1):.5f} in {time.time() - t0:.0f} s")
        save_checkpoint(work / "epoch.pt", {"student": student.state_dict(), "opt": opt.state_dict(), "epoch": epoch,
                                            "record": same})
    report = {
        "pairs": int(len(ep)), "held_out_pairs": int(len(h)),
        "original_on_randomised": feature_error(features(teacher, shown), target[h]),
        "distilled_on_randomised": feature_error(features(student, shown), target[h]),
        "distilled_on_clean": feature_error(features(student, pairs["clean"][h]), target[h]),
    }
    log("held-out feature error (share of the clean features' variance): "
        + ", ".join(f"{k} {v:.3f}" for k, v in report.items() if isinstance(v, float)))
    for cnn in net.encoders():
        if student.input_norm == "both" and cnn.input_norm == "none":
            cnn.widen_to_both()
        cnn.input_norm = student.input_norm
        cnn.load_state_dict(student.state_dict())
    if student.input_norm != cfg.net.input_norm:  # the checkpoint's config builds the distilled network
        cfg = cfg.model_copy(update={"net": cfg.net.model_copy(update={"input_norm": student.input_norm})})
    final = out / st.name / "final.pt"
    final.parent.mkdir(parents=True, exist_ok=True)
    src = load_checkpoint(model) if Path(model).suffix != ".onnx" else {}
    command = distill_command(model, dc, method, preset, stage, overrides)
    save_checkpoint(final, {"format": CKPT_FORMAT, "method": cfg.method, "stage": st.name, "config": cfg.model_dump_json(),
                            "net": net.state_dict(), "steps": int(src.get("steps", 0)), "episodes": 0,
                            "distill": {**record, "report": report, "command": command}})
    text = json.dumps({**record, "report": report, "command": command}, indent=1).encode()
    atomic_write(out / "distill.json", lambda f: f.write(text))
    log(f"wrote {final}")
    return final
