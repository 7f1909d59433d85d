"""PPO's fast path: with frozen encoders a block keeps each frame's encoding, and the update on
encodings equals the update on images."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from acemsl.train import Trainer, resolve_config


def _trainer(tmp_path, name, shared=True):
    cfg = resolve_config("ppo-aec", "smoke", seed=3, overrides=[
        "ppo.max_steps=4096", "ppo.buffer_size=128", "ppo.batch_size=64", "ppo.num_epoch=2",
        "net.encoder.freeze=true", f"net.shared_encoder={str(shared).lower()}"])
    tr = Trainer(cfg, cfg.stages[0], tmp_path / name, 0, quiet=True)
    obs, _ = tr.env.reset(seed=11)
    tr.learner.start(tr.env, obs)
    return tr


@pytest.mark.slow
@pytest.mark.parametrize("shared", [True, False])
def test_update_on_encodings_equals_update_on_images(tmp_path, shared, monkeypatch):
    fast, slow = _trainer(tmp_path, "fast", shared), _trainer(tmp_path, "slow", shared)
    slow.net.load_state_dict(fast.net.state_dict())
    slow.learner.opt.load_state_dict(fast.learner.opt.state_dict())
    b_fast = fast.learner.collect(fast.env)
    assert b_fast.image is None and b_fast.feat_pi.shape[-1] == fast.cfg.net.hidden_units
    assert (b_fast.feat_v is None) == shared
    # the same collection through the image path (the encoders are frozen in both)
    monkeypatch.setattr(type(slow.net), "encoders_frozen", lambda self: False)
    b_slow = slow.learner.collect(slow.env)
    monkeypatch.undo()
    assert b_slow.image is not None and b_slow.feat_pi is None
    torch.testing.assert_close(b_fast.action, b_slow.action)
    np.testing.assert_allclose(b_fast.advantage, b_slow.advantage, rtol=1e-5, atol=1e-6)
    enc_before = copy.deepcopy(fast.net.pi_encoder.state_dict())
    s_fast = fast.learner.update([b_fast])
    s_slow = slow.learner.update([b_slow])
    assert s_fast["policy_loss"] == pytest.approx(s_slow["policy_loss"], rel=1e-4, abs=1e-6)
    assert s_fast["value_loss"] == pytest.approx(s_slow["value_loss"], rel=1e-4, abs=1e-6)
    for (k, a), b in zip(fast.net.state_dict().items(), slow.net.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5, msg=k)
    for k, v in fast.net.pi_encoder.state_dict().items():  # frozen: untouched
        assert torch.equal(v, enc_before[k])
    fast.close()
    slow.close()


@pytest.mark.slow
def test_encoded_blocks_need_frozen_encoders(tmp_path):
    tr = _trainer(tmp_path, "x")
    block = tr.learner.collect(tr.env)
    for p in tr.net.pi_encoder.parameters():
        p.requires_grad_(True)
    with pytest.raises(ValueError, match="frozen encoders"):
        tr.learner.update([block])
    tr.close()
