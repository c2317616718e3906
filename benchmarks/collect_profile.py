"""Where a fast-mode collection step goes: cProfile of TorchRL's Collector on our env.

    python benchmarks/collect_profile.py "{}" prof > benchmarks/results/collect-profile.txt

The pipeline of ``fastslow bench --only collect`` without the agent loop around it:
``make_env`` (TorchRL ``GymEnv`` + ``StepCounter``, ``DoubleToFloat``, ``RewardSum``,
``InitTracker``, our ``DynamicsShift``) plus our ``OracleDetector``, a TorchRL
``Collector`` driving our ``FastActor`` (256 x 256), one thread. First argument: extra
``Collector`` keyword arguments as a Python dict literal; with a second argument, a
cProfile of 1,000 steps (sorted by cumulative time) follows the timing.
"""

import ast
import cProfile
import io
import pstats
import sys
import time

import torch
from torchrl.collectors import Collector

from fastslow.config import EnvConfig
from fastslow.envs import make_env
from fastslow.sac import make_sac
from fastslow.switching import OracleDetector

torch.set_num_threads(1)
env = make_env(EnvConfig(), seed=0)
env.append_transform(OracleDetector())
sac = make_sac(17, -torch.ones(6), torch.ones(6))
kw = ast.literal_eval(sys.argv[1]) if len(sys.argv) > 1 else {}
col = Collector(env, sac.fast_actor, frames_per_batch=250, total_frames=2500, **kw)
it = iter(col)
next(it)
t = time.perf_counter()
n = 0
for b in it:
    n += b.numel()
dt = time.perf_counter() - t
print(kw, f"{n} steps in {dt:.2f} s: {1000 * dt / n:.3f} ms/step")
if len(sys.argv) > 2:
    col2 = Collector(env, sac.fast_actor, frames_per_batch=250, total_frames=1000, **kw)
    pr = cProfile.Profile()
    pr.enable()
    for _ in col2:
        pass
    pr.disable()
    s = io.StringIO()
    st = pstats.Stats(pr, stream=s)
    st.sort_stats("cumulative").print_stats(45)
    print(s.getvalue()[:7000])
