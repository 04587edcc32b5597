"""The Python API in a few lines: demonstrations, K, an RBF reward, its gradients.

    python docs/examples/quickstart.py   # seconds on a CPU
"""

import jax
import jax.numpy as jnp

import jaxirl
from jaxirl.demos import expert_states
from jaxirl.experts import make_demos

# 10 episodes of seals/CartPole-v0's hand-written controller, recorded in gymnasium
# (no expert to train); the states as one [N, 4] array.
demos = make_demos("seals/CartPole-v0", demonstrator="scripted", episodes=10)
states = expert_states(demos)

# Host side (scikit-learn): K by the UCB1 bandit, then KMeans centres and widths.
choice = jaxirl.select_k(states, candidates=(2, 3), trials=5, seed=0)
params = jaxirl.init_rbf(states, choice.best_k, "learned", seed=0)  # RBFParams pytree

# The reward is pure JAX: jit, vmap and grad work on it, for states and for params.
r = jax.jit(jaxirl.reward)(params, states)  # [N]
dr_ds = jax.grad(jaxirl.reward, argnums=1)(params, jnp.asarray(states[0]))  # [4]
g = jax.grad(lambda p: jaxirl.reward(p, states).mean())(params)  # like params
print(f"K = {choice.best_k}, reward {r.shape}, dR/ds {dr_ds.shape}, "
      f"dR/dlog_widths {g.log_widths.shape}")
