"""Behaviour cloning with DAgger from the scripted search teacher (an extension, not in the paper).

``clone(run_dir, init_from)`` starts a policy from a checkpoint or exported ONNX file (e.g. the
shipped 2-drone model; ``None``: a fresh policy, its CNNs from ``net.encoder.init`` when that is
set), keeps its image encoder frozen, and fits its policy trunk (dense layers, LSTM) and action
head to the actions of :class:`acemsl.teacher.SearchTeacher`:

* round 0: the teacher flies every environment; later rounds: the student flies a growing share
  of the episodes (``1 - beta0 * beta_decay ** r``, drawn per episode) while the teacher labels
  every state it visits (DAgger, Ross et al. 2011), so that the student learns to recover from
  its own mistakes; where the student flies, the teacher counts a goal of its route as reached
  from farther away (``student_arrive``), so that a student passing it a little off is not sent
  back to it; the teacher's executed actions carry Gaussian noise, its labels do not (DART);
* after each round: ``epochs`` passes over all rounds' data in chunks of ``seq_len`` decision
  steps, starting from the LSTM state the student had there, resetting it where an episode
  starts; loss: mean squared error between the policy's mean and the teacher's action before
  ML-Agents' clip (``3 * a``, so that ``clip(mean) / 3`` is the teacher's action);
* the Gaussian's ``log_std`` is set to the log of the residuals' RMS (the maximum-likelihood
  value for the fitted mean), clipped to ``[log_std_min, 0]``.

The student sees only its own observation (camera, pose, last action, teammate); the teacher's
privileged map and view test only make the labels. The encoder's features are stored (float16),
not the images. Clones into the method's last stage (``stage``: another of its stages; the
drone count is the stage's, e.g. one for ``ppo-aec``). Writes ``RUN/STAGE/final.pt`` in the
training format (so ``acemsl eval RUN`` and ``acemsl train --init-from RUN/STAGE/final.pt`` take
it), ``RUN/imitate/round_R.pt`` (the data and weights after round R; an interrupted run resumes
from the last one) and
``RUN/imitate/rounds.jsonl`` (per round: who flew, SR, loss).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from acemsl.config import CloneConfig, ConfigError
from acemsl.nn import cloning_error, squash_action

__all__ = ["CloneConfig", "clone"]


def clone_record(cc: CloneConfig, init_from, method: str, preset: str, seed: int, overrides,
                 stage: str | None = None) -> dict:
    """What a cloning run was (stored in its ``final.pt`` as ``"imitate"``, read by ``train.lineage``),
    with the command that repeats it (``stage``: named when it is not the method's last)."""
    d = CloneConfig()
    args = [f"--{k.replace('_', '-')} {v}" for k, v in asdict(cc).items() if v != getattr(d, k)]
    sets = [f"--set {o}" for o in overrides or []]
    cmd = " ".join(["acemsl imitate RUN", *([f"--init-from {init_from}"] if init_from is not None else []),
                    f"--method {method}", f"--preset {preset}",
                    f"--seed {seed}", *([f"--stage {stage}"] if stage else []), *sets, *args])
    return {**asdict(cc), "init_from": None if init_from is None else str(init_from), "method": method,
            "preset": preset, "seed": seed, "overrides": list(overrides or []), "stage": stage, "command": cmd}


def _collect(env, net, teacher, cc: CloneConfig, beta: float, rng: np.random.Generator, log_std: torch.Tensor,
             gen: torch.Generator) -> tuple[dict, list[dict]]:
    """One round: ``round_steps`` decision steps in every environment; returns the data and the
    finished episodes (each with ``"student": bool``)."""
    T, E, N = cc.round_steps, env.E, env.N
    B = E * N
    L = cc.seq_len
    H = net.cfg.lstm_hidden
    feat = torch.zeros(T, B, net.cfg.hidden_units, dtype=torch.float16)
    vec = torch.zeros(T, B, env.vector_size)
    target = torch.zeros(T, B, 4)
    valid = torch.zeros(T, B, dtype=torch.bool)
    first = torch.zeros(T, B, dtype=torch.bool)
    h0 = torch.zeros(T // L, 2, B, H)
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    teacher.reset_envs(np.arange(E))
    student = rng.random(E) >= beta
    teacher.arrive = np.where(student, cc.student_arrive, cc.teacher_arrive)
    mem = net.initial_state(B)
    starting = torch.ones(B, dtype=torch.bool)
    episodes = []
    with torch.no_grad():
        for t in range(T):
            img = torch.from_numpy(np.ascontiguousarray(obs["image"])).reshape(1, B, *obs["image"].shape[2:])
            v = torch.from_numpy(np.ascontiguousarray(obs["vector"])).reshape(1, B, -1)
            if t % L == 0:
                h0[t // L] = torch.stack(mem[:2])
            enc = net._encode_pi(img)  # once: stored, and the policy trunk reads it
            f_pi, (ph, pc) = net.pi(enc, net._vec(v), mem[:2])
            mu, new_mem = net.mu(f_pi), (ph, pc, mem[2], mem[3])
            a_teacher = teacher.act()
            feat[t], vec[t] = enc[0].half(), v[0]
            target[t] = torch.from_numpy(a_teacher.reshape(B, 4))
            first[t] = starting
            sample = mu[0] + log_std.exp() * torch.randn(mu[0].shape, generator=gen)
            a_student = squash_action(sample).numpy().reshape(E, N, 4)
            noisy = np.clip(a_teacher + cc.action_noise * rng.standard_normal(a_teacher.shape), -1.0, 1.0)
            act = np.where(student[:, None, None], a_student, noisy).astype(np.float32)
            obs, _, te, tr, info = env.step(act)
            valid[t] = torch.from_numpy(info["alive"].reshape(B))
            for ep in info["episodes"]:  # how far along its route the team's farthest drone got
                episodes.append({**ep, "student": bool(student[ep["env"]]), "progress": int(teacher.step_i[ep["env"]].max())})
            teacher.observe_step(te, tr, info)
            done = np.asarray(info["episode_done"])
            if done.any():
                student[done] = rng.random(int(done.sum())) >= beta
                teacher.arrive = np.where(student, cc.student_arrive, cc.teacher_arrive)
            reset = torch.from_numpy((te | tr).reshape(B) | np.repeat(done, N))
            keep = (~reset).float()[:, None]
            mem = tuple(m * keep for m in new_mem)
            starting = reset
    return {"feat": feat, "vec": vec, "target": target, "valid": valid, "first": first, "h0": h0}, episodes


def _fit(net, data: list[dict], cc: CloneConfig, opt, gen: torch.Generator) -> tuple[float, torch.Tensor]:
    """``epochs`` passes over all chunks; returns the last epoch's mean loss and the RMS residual per
    action dimension (before the clip)."""
    L = cc.seq_len
    chunks = [(r, j, b) for r, d in enumerate(data) for j in range(d["h0"].shape[0]) for b in range(d["h0"].shape[2])]
    params = [p for p in net.parameters() if p.requires_grad]
    net.train()
    loss_sum, count, sq = 0.0, 0.0, torch.zeros(4)
    for epoch in range(cc.epochs):
        order = torch.randperm(len(chunks), generator=gen).tolist()
        loss_sum, count, sq = 0.0, 0.0, torch.zeros(4)
        for i in range(0, len(order), cc.batch_seqs):
            sel = [chunks[k] for k in order[i:i + cc.batch_seqs]]
            def g(key):
                return torch.stack([data[r][key][j * L:(j + 1) * L, b] for r, j, b in sel], 1)
            feat, vec, tgt, valid, first = g("feat").float(), g("vec"), g("target"), g("valid"), g("first")
            h = torch.stack([data[r]["h0"][j, 0, b] for r, j, b in sel])
            c = torch.stack([data[r]["h0"][j, 1, b] for r, j, b in sel])
            x = net.pi.mlp(torch.cat([feat, net._vec(vec)], -1))
            ys = []
            for t in range(L):
                keep = (~first[t]).float()[:, None]
                h, c = h * keep, c * keep
                y, (h1, c1) = net.pi.lstm(x[t:t + 1], (h[None], c[None]))
                h, c = h1[0], c1[0]
                ys.append(y[0])
            mu = net.mu(torch.stack(ys))
            err = cloning_error(mu, tgt) * valid[..., None]
            n = valid.sum().clamp(min=1)
            loss = err.sum() / (n * 4)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 0.5)
            opt.step()
            loss_sum += float(loss.detach()) * float(n)
            count += float(n)
            sq += err.detach().sum((0, 1))
    net.eval()
    return loss_sum / max(count, 1.0), (sq / max(count, 1.0)).sqrt()


def clone(run_dir: str | Path, init_from: str | Path | None, method: str = "acemsl", preset: str = "cpu", seed: int = 0,
          overrides: list[str] | None = None, cc: CloneConfig | None = None, log=print,
          stage: str | None = None) -> Path:
    """Fit the policy of ``init_from`` to the search teacher (see the module docstring) in the
    method's stage ``stage`` (default: its last); returns the path of ``RUN/STAGE/final.pt``. A run
    directory with rounds already done resumes after them."""
    from acemsl.env.cts import CTSVecEnv
    from acemsl.teacher import SearchTeacher
    from acemsl.checkpoint import CKPT_FORMAT, save_checkpoint
    from acemsl.trainer import stage_network

    cc = cc or CloneConfig()
    run_dir = Path(run_dir)
    cfg, stage, env_cfg, net, named = stage_network(method, preset, seed, overrides, stage, init_from)
    name = stage.name
    if stage.algo != "ppo" or not cfg.net.use_lstm:
        raise ConfigError(f"stage: {name!r} of method {method!r} is not a recurrent PPO stage to clone into")
    env_cfg = env_cfg.model_copy(update={"epsilon": cc.tdl})
    for cnn in net.encoders():
        cnn.requires_grad_(False)
    net.eval()
    out = run_dir / "imitate"
    out.mkdir(parents=True, exist_ok=True)
    (out / "clone_config.json").write_text(json.dumps(clone_record(cc, init_from, method, preset, seed, overrides, named), indent=1))
    if init_from is not None and str(init_from).endswith(".onnx"):  # the start's lineage, as training records it
        from acemsl.checkpoint import ONNX_LINEAGE, atomic_write, onnx_lineage

        rec = run_dir / stage.name / ONNX_LINEAGE
        if not rec.exists():
            text = json.dumps(onnx_lineage(init_from), indent=1).encode()
            atomic_write(rec, lambda f: f.write(text))
    env = CTSVecEnv(env_cfg, seed=seed)
    t0 = time.time()
    teacher = SearchTeacher(env, voxel=cc.voxel, margin=cc.margin, speed=cc.speed, lookahead=cc.lookahead,
                            teammate_clearance=cc.teammate_clearance, route=cc.route,
                            sweep_spacing=cc.sweep_spacing, spin=cc.spin)
    log(f"teacher ready in {time.time() - t0:.0f} s (spots without a reach point: {teacher.skipped or 'none'})")
    params = [p for p in net.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=cc.learning_rate)
    gen = torch.Generator().manual_seed(seed)
    data: list[dict] = []
    done = sorted(out.glob("round_*.pt"))
    if done:  # resume: every round's data, the weights and optimiser after the last one
        for f in done:
            d = torch.load(f, map_location="cpu", weights_only=True)
            data.append(d["data"])
        net.load_state_dict(d["net"])
        opt.load_state_dict(d["opt"])
        gen.set_state(d["gen"])
        log(f"resumed after round {len(done) - 1}")
    agent_steps = sum(int(d["valid"].sum()) for d in data)
    with open(out / "rounds.jsonl", "a") as rec:
        for r in range(len(data), cc.rounds):
            beta = cc.beta0 * cc.beta_decay ** r
            t1 = time.time()
            rng = np.random.default_rng(np.random.SeedSequence([seed, r]))  # the same with or without a resume
            d, eps = _collect(env, net, teacher, cc, beta, rng, net.log_std.detach().clone(), gen)
            data.append(d)
            agent_steps += int(d["valid"].sum())
            t2 = time.time()
            loss, rms = _fit(net, data, cc, opt, gen)
            with torch.no_grad():
                net.log_std.copy_(rms.clamp(min=1e-6).log().clamp(cc.log_std_min, 0.0))
            by = {k: [e for e in eps if e["student"] == k] for k in (False, True)}
            row = {"round": r, "beta": beta, "collect_s": round(t2 - t1, 1), "fit_s": round(time.time() - t2, 1),
                   "agent_steps": agent_steps, "loss": loss, "rms": rms.tolist(), "log_std": net.log_std.tolist(),
                   "layouts": sorted({int(x.get("layout_seed", 0)) for x in eps})}  # the rooms the round's episodes took place in
            for k, name in ((False, "teacher"), (True, "student")):
                e = by[k]
                row[f"{name}_episodes"] = len(e)
                row[f"{name}_sr"] = float(np.mean([x["success"] for x in e])) if e else None
                h = [x for x in e if x["hidden"]]
                row[f"{name}_hidden_sr"] = float(np.mean([x["success"] for x in h])) if h else None
                row[f"{name}_hidden_progress"] = float(np.mean([x["progress"] for x in h])) if h else None
                row[f"{name}_crashes"] = float(np.mean([x["crashes"] for x in e])) if e else None
            # the round's file first: a row never names a round whose data and weights are lost
            save_checkpoint(out / f"round_{r:02d}.pt", {"data": d, "net": net.state_dict(),
                                                      "opt": opt.state_dict(), "gen": gen.get_state()})
            rec.write(json.dumps(row) + "\n")
            rec.flush()
            log(json.dumps(row))
    env.close()
    final = run_dir / stage.name / "final.pt"
    final.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(final, {"format": CKPT_FORMAT, "method": cfg.method, "stage": stage.name,
                            "config": cfg.model_dump_json(), "net": net.state_dict(), "steps": agent_steps,
                            "episodes": 0, "imitate": clone_record(cc, init_from, method, preset, seed, overrides, named)})
    log(f"wrote {final}")
    return final
