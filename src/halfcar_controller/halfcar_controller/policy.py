"""A controller that runs a policy file: a linear or small tanh MLP policy in numpy weights.

The policy sees the normalised measurement (the ten values of `base.pack_measurement`,
``[z1, z2, y1, y2, z1'', z2'', d1, d2, d1', d2']``)

    x = (m - mean) / scale

and commands, saturated as every controller (SPEC section 3),

    linear:  u = clip(W x + b, -force_limit, force_limit)            W (2, 10), b (2,)
    mlp:     u = clip(W2 tanh(W1 x + b1) + b2, -limit, limit)        W1 (H, 10), W2 (2, H)

A policy file is a numpy ``.npz`` with the arrays ``mean``, ``scale`` and either ``W``,
``b`` (linear) or ``W1``, ``b1``, ``W2``, ``b2`` (MLP, 1 <= H <= `MAX_HIDDEN`): no
deep-learning framework at run time.  The policy is memoryless (its state is only the
initialised flag), so it is the same law in the embedded graph, the environment and
``policy_node``.  docs/gym.md says how the committed one was trained.
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np

from halfcar_plant.jit import kernel
from halfcar_plant.parameters import ParameterError, shown

from halfcar_controller.base import MEASUREMENT_SIZE, KernelController

DEFAULT_POLICY = Path(__file__).resolve().parent / 'policies' / 'linear_v0.npz'
"""The policy trained in the repository (docs/gym.md), installed as package data; an empty
``policy_file`` means this one."""

MAX_HIDDEN = 256
"""Most hidden units of an MLP policy."""

HEAD = 2 + 2 * MEASUREMENT_SIZE
"""Leading entries of the kernel's parameter vector: force_limit, H, mean (10), scale (10)."""


@kernel(nrt=False)
def policy_step(p, s, m, dt, u):
    """One policy evaluation (module docstring) for one vehicle; allocates nothing.

    p = [force_limit, H, mean (10), scale (10), weights]; H = 0: W (2 x 10, row-major), b (2);
    H > 0: W1 (H x 10), b1 (H), W2 (2 x H), b2 (2).  s = [initialised, H hidden values]
    (scratch of this step: the policy has no memory).
    """
    lim = p[0]
    h = int(p[1])
    n = MEASUREMENT_SIZE
    o = HEAD
    s[0] = 1.0
    if h == 0:
        for i in range(2):
            v = p[o + 2 * n + i]
            for j in range(n):
                v += p[o + i * n + j] * ((m[j] - p[2 + j]) / p[2 + n + j])
            u[i] = min(max(v, -lim), lim)
        return
    for k in range(h):
        v = p[o + h * n + k]
        for j in range(n):
            v += p[o + k * n + j] * ((m[j] - p[2 + j]) / p[2 + n + j])
        s[1 + k] = math.tanh(v)
    o2 = o + h * n + h
    for i in range(2):
        v = p[o2 + 2 * h + i]
        for k in range(h):
            v += p[o2 + i * h + k] * s[1 + k]
        u[i] = min(max(v, -lim), lim)


def _fail(path, why: str) -> ParameterError:
    return ParameterError(f'policy_node.policy_file = {shown(str(path))}: {why}')


def load_policy(path) -> dict[str, np.ndarray]:
    """The arrays of policy file `path` ('' = `DEFAULT_POLICY`), checked, as float64.

    Raises
    ------
    ParameterError
        One line naming the file and what is wrong (missing, not an npz, a missing or
        misshapen array, a non-finite value, a scale <= 0).
    """
    file = DEFAULT_POLICY if str(path) == '' else Path(path)
    if not file.is_file():
        raise _fail(path, 'no such file: expected a policy .npz (docs/gym.md)')
    try:
        with np.load(file, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k], dtype=float) for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise _fail(path, f'not a numpy .npz of arrays ({" ".join(str(err).split())[:120]})'
                    ) from None
    linear = ('W', 'b')
    mlp = ('W1', 'b1', 'W2', 'b2')
    kind = linear if 'W' in arrays else mlp
    missing = [k for k in ('mean', 'scale', *kind) if k not in arrays]
    if missing:
        raise _fail(path, f'no array {missing[0]}: expected mean, scale and W, b (linear) or '
                    'W1, b1, W2, b2 (MLP)')
    h = 0 if kind == linear else arrays['W1'].shape[0] if arrays['W1'].ndim == 2 else -1
    n = MEASUREMENT_SIZE
    shapes = ({'W': (2, n), 'b': (2,)} if h == 0 else
              {'W1': (h, n), 'b1': (h,), 'W2': (2, h), 'b2': (2,)})
    shapes.update(mean=(n,), scale=(n,))
    for k, want in shapes.items():
        if arrays[k].shape != want or (k == 'W1' and not 1 <= h <= MAX_HIDDEN):
            raise _fail(path, f'array {k} has shape {arrays[k].shape}: expected {want}'
                        + (f' with 1 <= H <= {MAX_HIDDEN}' if k == 'W1' else ''))
        if not np.all(np.isfinite(arrays[k])):
            raise _fail(path, f'array {k} has a non-finite value')
    if not np.all(arrays['scale'] > 0.0):
        raise _fail(path, 'array scale has a value <= 0: expected positive scales')
    return {k: arrays[k] for k in shapes}


def save_policy(path, mean, scale, W=None, b=None, **mlp) -> None:
    """Write a policy file: ``W, b`` (linear) or ``W1=, b1=, W2=, b2=`` (MLP)."""
    arrays = {'mean': mean, 'scale': scale}
    arrays.update({'W': W, 'b': b} if W is not None else mlp)
    np.savez(path, **{k: np.asarray(v, dtype=float) for k, v in arrays.items()})


def policy_vector(arrays, force_limit: float) -> np.ndarray:
    """The kernel's parameter vector (see `policy_step`) of checked `arrays`."""
    h = 0 if 'W' in arrays else arrays['W1'].shape[0]
    weights = ([arrays['W'], arrays['b']] if h == 0 else
               [arrays['W1'], arrays['b1'], arrays['W2'], arrays['b2']])
    return np.concatenate([[float(force_limit), float(h)], arrays['mean'], arrays['scale'],
                           *[np.ravel(w) for w in weights]])


class PolicyController(KernelController):
    """The policy of a policy file as a controller core (module docstring).

    Parameters
    ----------
    policy_file : str or Path
        The ``.npz`` (empty: `DEFAULT_POLICY`), read and checked once here.
    force_limit : float
        |u| limit [N].
    """

    KIND = 6
    step = staticmethod(policy_step)

    def __init__(self, policy_file='', force_limit: float = 2500.0):
        self.policy_file = str(policy_file)
        self.force_limit = float(force_limit)
        self.arrays = load_policy(policy_file)
        self._S = None
        self.reset()

    def params(self, dt: float) -> np.ndarray:
        """The kernel's parameter vector (see `policy_step`)."""
        return policy_vector(self.arrays, self.force_limit)

    def state_size(self, dt: float) -> int:
        """Length of the state vector: the flag and the hidden layer's scratch."""
        return 1 + (0 if 'W' in self.arrays else self.arrays['W1'].shape[0])
