"""PPO and SAC are the trainer's one learner interface (acemsl.algo.Learner); PPO also takes Ray's blocks."""

import inspect

from acemsl.algo import DistributedLearner, Learner
from acemsl.algo.ppo import PPO
from acemsl.algo.sac import SAC


def _methods(protocol) -> dict[str, inspect.Signature]:
    own = {n for c in protocol.__mro__ if c.__module__ == "acemsl.algo" for n, v in vars(c).items()
           if inspect.isfunction(v) and not n.startswith("_")}
    return {n: inspect.signature(getattr(protocol, n)) for n in own}


def test_both_learners_have_the_interface_the_trainer_drives():
    for cls in (PPO, SAC):
        for name, sig in _methods(Learner).items():
            assert callable(getattr(cls, name, None)), (cls.__name__, name)
            assert list(inspect.signature(getattr(cls, name)).parameters)[:len(sig.parameters)] == list(sig.parameters), \
                (cls.__name__, name)


def test_ppo_takes_blocks_collected_elsewhere():
    assert set(_methods(DistributedLearner)) - set(_methods(Learner)) == {"absorb"}
    assert callable(PPO.absorb)
