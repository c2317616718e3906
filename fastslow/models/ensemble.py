"""The shared dynamics model: a probabilistic ensemble on plain tensors.

Each member is an MLP that maps a normalised ``(observation, action)`` to a Gaussian
over the normalised ``(state change, reward)``. All members run in one batched
computation (``torch.baddbmm`` over a stacked weight tensor), never a Python loop over
members. The log-variance is soft-bounded between learned limits (PETS, Chua et al.
2018, the paper's ref. [1]).

TorchRL has no probabilistic ensemble, so this one is ours. The tensor-level
:meth:`GaussianEnsemble.predict` is what hot loops (planning, MBPO rollouts) call; the
TensorDict wrapper :class:`~fastslow.models.module.DynamicsModule` sits around it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Literal, cast

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from fastslow.devices import randn, randperm

__all__ = [
    "EnsembleLinear",
    "FoldedMeanModel",
    "GaussianEnsemble",
    "Propagation",
    "WeightsVersion",
]

#: How a rollout picks the member that predicts each particle's next step:
#: ``random_member`` a random elite per particle and step (TS-1), ``fixed_member`` one
#: elite per particle for the whole rollout (TS-inf), ``mean`` the elites' average mean.
Propagation = Literal["random_member", "fixed_member", "mean"]


class EnsembleLinear(nn.Module):
    """``members`` independent linear layers applied as one batched matmul.

    Args:
        members: Number of ensemble members ``E``.
        in_features: Input width.
        out_features: Output width.

    Examples:
        >>> layer = EnsembleLinear(3, 4, 2)
        >>> layer(torch.randn(3, 10, 4)).shape
        torch.Size([3, 10, 2])
    """

    def __init__(self, members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.members, self.in_features, self.out_features = members, in_features, out_features
        self.weight = nn.Parameter(torch.empty(members, in_features, out_features))
        self.bias = nn.Parameter(torch.zeros(members, 1, out_features))
        bound = 1.0 / math.sqrt(in_features)
        nn.init.uniform_(self.weight, -bound, bound)  # nn.Linear's default scale

    def forward(self, x: Tensor, members: Tensor | None = None) -> Tensor:
        """Apply member ``m``'s layer to ``x[m]``.

        Args:
            x: ``[M, B, in_features]``.
            members: ``[M]`` member indices; ``None`` means all ``E`` members in order.

        Returns:
            ``[M, B, out_features]``.
        """
        if members is None:
            return torch.baddbmm(self.bias, x, self.weight)
        return torch.baddbmm(self.bias[members], x, self.weight[members])


class WeightsVersion:
    """A module's tensors and their in-place version counters, taken at one moment.

    :meth:`matches` holds while the module has the same tensor objects and none of them
    was changed in place since: an optimizer step, ``copy_``, ``load_state_dict``,
    :meth:`GaussianEnsemble.set_elites` and :meth:`GaussianEnsemble.fit_normalizers` all
    count. The key keeps the tensors alive, so a tensor replaced by assignment cannot
    pass its ``id`` on to the one that replaced it. A write through ``.data`` bypasses
    PyTorch's version counters and is not seen; nothing in this library writes so.

    Examples:
        >>> layer = torch.nn.Linear(2, 2)
        >>> key = WeightsVersion(layer)
        >>> with torch.no_grad():
        ...     _ = layer.weight.mul_(2)
        >>> key.matches(layer)
        False
    """

    def __init__(self, module: nn.Module) -> None:
        self.tensors = [*module.parameters(), *module.buffers()]
        self.versions = [t._version for t in self.tensors]

    def matches(self, module: nn.Module) -> bool:
        """Whether ``module`` holds the same tensors, unchanged since the key was taken."""
        now = [*module.parameters(), *module.buffers()]
        return len(now) == len(self.tensors) and all(
            a is b and a._version == v
            for a, b, v in zip(now, self.tensors, self.versions, strict=True)
        )


class GaussianEnsemble(nn.Module):
    """A probabilistic ensemble that predicts state change and reward.

    Inputs are normalised with statistics fitted on the training data
    (:meth:`fit_normalizers`), and so are targets; predictions come back in real units,
    as the next observation (observation + predicted change) and the reward.

    Args:
        obs_dim: Observation size.
        act_dim: Action size.
        members: Ensemble members ``E`` (default 7).
        elites: Members used for prediction, chosen on holdout data (default 5).
        hidden_layers: Hidden layers per member (paper: 2; mbrl-lib's HalfCheetah: 4).
        hidden_size: Units per hidden layer (paper: 200).

    Examples:
        >>> model = GaussianEnsemble(obs_dim=3, act_dim=1, members=4, elites=2)
        >>> next_obs, reward = model.predict(torch.zeros(8, 3), torch.zeros(8, 1))
        >>> next_obs.shape, reward.shape
        (torch.Size([8, 3]), torch.Size([8, 1]))
    """

    #: Rows per member above which a no-grad forward pass is chunked.
    infer_chunk_rows: int = 2048

    # Registered buffers (set in ``__init__``), declared so type checkers see tensors.
    in_mean: Tensor
    in_std: Tensor
    out_mean: Tensor
    out_std: Tensor
    elite_idx: Tensor

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        *,
        members: int = 7,
        elites: int = 5,
        hidden_layers: int = 2,
        hidden_size: int = 200,
    ) -> None:
        super().__init__()
        if not 1 <= elites <= members:
            raise ValueError(
                f"GaussianEnsemble: need 1 <= elites <= members, got elites="
                f"{elites}, members={members}"
            )
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.members, self.num_elites = members, elites
        self.in_dim, self.out_dim = obs_dim + act_dim, obs_dim + 1
        widths = [self.in_dim] + [hidden_size] * hidden_layers
        self.layers = nn.ModuleList(
            EnsembleLinear(members, a, b) for a, b in itertools.pairwise(widths)
        )
        self.head = EnsembleLinear(members, widths[-1], 2 * self.out_dim)
        self.max_logvar = nn.Parameter(torch.full((1, 1, self.out_dim), 0.5))
        self.min_logvar = nn.Parameter(torch.full((1, 1, self.out_dim), -10.0))
        self.register_buffer("in_mean", torch.zeros(self.in_dim))
        self.register_buffer("in_std", torch.ones(self.in_dim))
        self.register_buffer("out_mean", torch.zeros(self.out_dim))
        self.register_buffer("out_std", torch.ones(self.out_dim))
        self.register_buffer("elite_idx", torch.arange(elites))

    # ------------------------------------------------------------------ normalisation
    @torch.no_grad()
    def fit_normalizers(self, inputs: Tensor, targets: Tensor) -> None:
        """Set input and target statistics from training data.

        Args:
            inputs: ``[N, obs_dim + act_dim]`` concatenated observations and actions.
            targets: ``[N, obs_dim + 1]`` concatenated state changes and rewards.
        """
        for (mean, std), data in (
            ((self.in_mean, self.in_std), inputs),
            ((self.out_mean, self.out_std), targets),
        ):
            mean.copy_(data.mean(0))
            s = data.std(0) if data.shape[0] > 1 else torch.ones_like(mean)
            std.copy_(torch.where(s < 1e-6, torch.ones_like(s), s))

    def normalize_inputs(self, obs: Tensor, action: Tensor) -> Tensor:
        """``(observation, action)`` -> normalised network input."""
        return (torch.cat([obs, action], -1) - self.in_mean) / self.in_std

    def targets(self, obs: Tensor, next_obs: Tensor, reward: Tensor) -> Tensor:
        """Real transition -> normalised training target ``(state change, reward)``."""
        return (torch.cat([next_obs - obs, reward], -1) - self.out_mean) / self.out_std

    # ------------------------------------------------------------------------ network
    def forward(
        self, x: Tensor, members: Tensor | None = None, *, mean_only: bool = False
    ) -> tuple[Tensor, Tensor]:
        """Gaussian parameters in normalised target space.

        Args:
            x: ``[M, B, in_dim]`` normalised inputs, one slice per member used.
            members: ``[M]`` member indices; ``None`` means all members.
            mean_only: Skip the log-variance (deterministic inference); the second
                output is then an empty tensor.

        Returns:
            ``(mean, logvar)``, each ``[M, B, out_dim]``, in the weights' dtype.
        """
        rows = self.infer_chunk_rows
        if not torch.is_grad_enabled() and x.shape[1] > rows:
            # Inference on many rows: chunk them so the intermediates stay in cache and
            # under the allocator's mmap threshold (see fastslow.perf).
            parts = [
                self._forward(x[:, s : s + rows], members, mean_only)
                for s in range(0, x.shape[1], rows)
            ]
            return torch.cat([p[0] for p in parts], 1), torch.cat([p[1] for p in parts], 1)
        return self._forward(x, members, mean_only)

    def _forward(
        self, x: Tensor, members: Tensor | None, mean_only: bool = False
    ) -> tuple[Tensor, Tensor]:
        x = x.to(self.head.weight.dtype)
        inplace = not torch.is_grad_enabled()  # saves an allocation per layer at inference
        for layer in self.layers:
            x = F.silu(layer(x, members), inplace=inplace)
        if mean_only:
            out = self.out_dim
            w, b = self.head.weight[..., :out], self.head.bias[..., :out]
            if members is not None:
                w, b = w[members], b[members]
            return torch.baddbmm(b, x, w), x.new_empty(0)
        if torch.is_autocast_enabled(x.device.type):
            # a bfloat16 autocast (model.precision) runs the hidden layers only: the
            # head's means and log-variances, hence the NLL, stay float32
            with torch.autocast(x.device.type, enabled=False):
                mean, raw = self.head(x.float(), members).chunk(2, dim=-1)
        else:
            mean, raw = self.head(x, members).chunk(2, dim=-1)
        logvar = self.max_logvar - F.softplus(self.max_logvar - raw)
        logvar = self.min_logvar + F.softplus(logvar - self.min_logvar)
        return mean, logvar

    @torch.no_grad()
    def subset(
        self,
        members: Tensor,
        dtype: torch.dtype | None = None,
        *,
        out: GaussianEnsemble | None = None,
    ) -> GaussianEnsemble:
        """A snapshot holding only ``members`` (in that order), all of them elites.

        ``step_members(obs, act, None)`` on the snapshot equals
        ``step_members(obs, act, members)`` on this ensemble, without gathering the
        members' weights at every call: planners rolling out on the elites build it
        once per model version. The copy does not train or follow this ensemble.

        Args:
            members: Member indices ``[M]``.
            dtype: Dtype of the copied network weights (``None``: unchanged); the
                normalisers stay float32, and predictions take and return float32.
            out: An earlier snapshot of as many members to refresh in place (the same
                object stays valid for a ``torch.compile``d rollout); ``None`` builds one.

        Examples:
            >>> m = GaussianEnsemble(3, 1, members=4, elites=2, hidden_size=8)
            >>> idx = torch.tensor([2, 0])
            >>> obs, act = torch.randn(2, 5, 3), torch.randn(2, 5, 1)
            >>> a = m.step_members(obs, act, idx, deterministic=True)[0]
            >>> b = m.subset(idx).step_members(obs, act, None, deterministic=True)[0]
            >>> bool(torch.equal(a, b))
            True
        """
        idx = members.to(self.elite_idx.device).long().flatten()
        n = int(idx.numel())
        twin = out
        if twin is None or twin.members != n:
            with torch.random.fork_rng(devices=[]):  # its init must not move the global RNG
                twin = GaussianEnsemble(
                    self.obs_dim,
                    self.act_dim,
                    members=n,
                    elites=n,
                    hidden_layers=len(self.layers),
                    # cast: ``layers`` holds only EnsembleLinear (built in __init__).
                    hidden_size=cast(EnsembleLinear, self.layers[0]).out_features,
                ).to(self.elite_idx.device)
        for mine, theirs in zip([*twin.layers, twin.head], [*self.layers, self.head], strict=True):
            mine.weight.copy_(theirs.weight[idx])
            mine.bias.copy_(theirs.bias[idx])
        for name in ("max_logvar", "min_logvar"):
            getattr(twin, name).copy_(getattr(self, name))
        for name in ("in_mean", "in_std", "out_mean", "out_std"):
            getattr(twin, name).copy_(getattr(self, name))
        twin.requires_grad_(False)
        if dtype is not None and twin.head.weight.dtype != dtype:
            for module in [*twin.layers, twin.head]:
                module.to(dtype)
        return twin

    def version(self) -> WeightsVersion:
        """The ensemble's weights and buffers (the elites and normalisers among them) now.

        Snapshots of the ensemble (:meth:`subset`, :class:`FoldedMeanModel`) are rebuilt
        when it no longer :meth:`~WeightsVersion.matches` the ensemble.

        Examples:
            >>> m = GaussianEnsemble(3, 1, members=2, elites=1, hidden_size=8)
            >>> key = m.version()
            >>> key.matches(m)
            True
            >>> m.set_elites(torch.tensor([1]))
            >>> key.matches(m)
            False
        """
        return WeightsVersion(self)

    @property
    def elites(self) -> Tensor:
        """Indices of the elite members (best on holdout)."""
        return self.elite_idx

    def set_elites(self, idx: Tensor) -> None:
        """Choose the elite members."""
        idx = torch.as_tensor(idx, dtype=torch.long, device=self.elite_idx.device).flatten()
        if idx.numel() != self.num_elites or idx.min() < 0 or idx.max() >= self.members:
            raise ValueError(
                f"GaussianEnsemble.set_elites: expected {self.num_elites} indices "
                f"in [0, {self.members}), got {idx.tolist()}"
            )
        self.elite_idx.copy_(idx)

    # --------------------------------------------------------------------- prediction
    @torch.no_grad()
    def step_members(
        self,
        obs: Tensor,
        action: Tensor,
        members: Tensor | None,
        *,
        deterministic: bool = False,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Predict with member ``members[m]`` for the rows of slice ``m``: the cheapest path.

        Inputs arranged per member cost one network pass per row; planners keep their
        particles arranged this way for a whole rollout (``fixed_member``).

        Args:
            obs: ``[M, B, obs_dim]``.
            action: ``[M, B, act_dim]``.
            members: ``[M]`` member indices; ``None`` means all members in order.
            deterministic: Return the Gaussian mean instead of a sample.
            generator: RNG for the sample.

        Returns:
            ``(next_obs [M, B, obs_dim], reward [M, B, 1])``.
        """
        mean, logvar = self(self.normalize_inputs(obs, action), members, mean_only=deterministic)
        mean = mean.float()
        if not deterministic:
            noise = randn(*mean.shape, device=mean.device, dtype=mean.dtype, generator=generator)
            mean = mean + noise * torch.exp(0.5 * logvar.float())
        out = mean * self.out_std + self.out_mean
        return obs + out[..., : self.obs_dim], out[..., self.obs_dim :]

    def assign_members(self, n: int, generator: torch.Generator | None = None) -> Tensor:
        """A balanced random assignment of ``n`` particles to elite members.

        Returns:
            ``[n]`` member indices, each elite used ``n // elites`` or one more times.
        """
        reps = -(-n // self.num_elites)
        idx = self.elite_idx.repeat(reps)[:n]
        return idx[randperm(n, generator=generator, device=idx.device)]

    @torch.no_grad()
    def predict(
        self,
        obs: Tensor,
        action: Tensor,
        *,
        mode: Propagation = "random_member",
        members: Tensor | None = None,
        deterministic: bool = False,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Next observation and reward for a batch of ``(observation, action)``.

        Args:
            obs: ``[N, obs_dim]``.
            action: ``[N, act_dim]``.
            mode: ``random_member`` (a random elite per row, drawn anew each call),
                ``fixed_member`` (the elite given per row in ``members``, kept by the
                caller across a rollout; see :meth:`assign_members`) or ``mean`` (the
                average of the elites' means; deterministic).
            members: ``[N]`` member per row, for ``fixed_member``.
            deterministic: Return Gaussian means instead of samples.
            generator: RNG for member choice and samples.

        Returns:
            ``(next_obs [N, obs_dim], reward [N, 1])``.
        """
        n = obs.shape[0]
        if mode == "mean":
            k = self.num_elites
            nxt, rew = self.step_members(
                obs.expand(k, *obs.shape),
                action.expand(k, *action.shape),
                self.elite_idx,
                deterministic=True,
            )
            return nxt.mean(0), rew.mean(0)
        if mode == "random_member":
            members = self.assign_members(n, generator)
        elif mode == "fixed_member":
            if members is None or members.shape != (n,):
                raise ValueError(
                    f"GaussianEnsemble.predict: mode='fixed_member' needs "
                    f"members of shape [{n}], got "
                    f"{None if members is None else tuple(members.shape)}"
                )
        else:
            raise ValueError(
                f"GaussianEnsemble.predict: unknown mode {mode!r}; expected "
                "'random_member', 'fixed_member' or 'mean'"
            )
        assert members is not None
        # Group rows by member so each row costs one member's pass, not all of them.
        order = torch.argsort(members, stable=True)
        counts = torch.bincount(members, minlength=self.members)
        used = torch.nonzero(counts).flatten()
        per = counts[used]
        if bool((per == per[0]).all()):
            m, b = used.numel(), int(per[0])
            nxt, rew = self.step_members(
                obs[order].view(m, b, -1),
                action[order].view(m, b, -1),
                used,
                deterministic=deterministic,
                generator=generator,
            )
            nxt, rew = nxt.reshape(n, -1), rew.reshape(n, 1)
        else:  # unbalanced: every used member on every row, then pick
            m = used.numel()
            nxt_all, rew_all = self.step_members(
                obs.expand(m, *obs.shape),
                action.expand(m, *action.shape),
                used,
                deterministic=deterministic,
                generator=generator,
            )
            slot = torch.searchsorted(used, members)
            rows = torch.arange(n, device=obs.device)
            return nxt_all[slot, rows], rew_all[slot, rows]
        out_next, out_rew = torch.empty_like(nxt), torch.empty_like(rew)
        out_next[order], out_rew[order] = nxt, rew
        return out_next, out_rew


class FoldedMeanModel:
    """The ensemble's deterministic mean prediction with its normalisers folded in.

    Input standardisation is folded into the first layer and target de-standardisation
    into the mean half of the head, so one planning step is ``cat``, the matmuls, SiLU
    and one add: four fewer elementwise passes per step than
    :meth:`GaussianEnsemble.step_members`, which matters where a step is a few hundred
    microseconds (the paper's single 2x200 model). It is a snapshot: rebuild it after
    the model changes (:class:`~fastslow.planners.ModelReturn` does, by weight version).

    Args:
        model: The ensemble.
        dtype: Dtype of the folded weights (``torch.float32`` or ``torch.bfloat16``);
            inputs and outputs stay float32.
        members: Keep only these members, in this order (``None``: all). A planner that
            evaluates on the elites folds them once instead of gathering their weights
            at every step.

    Examples:
        >>> m = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=8)
        >>> obs, act = torch.randn(2, 5, 3), torch.randn(2, 5, 1)
        >>> a = m.step_members(obs, act, None, deterministic=True)[0]
        >>> b = FoldedMeanModel(m).step_members(obs, act, None)[0]
        >>> bool(torch.allclose(a, b, atol=1e-5))
        True
        >>> c = FoldedMeanModel(m, members=torch.tensor([1])).step_members(obs[1:], act[1:], None)
        >>> bool(torch.allclose(a[1:], c[0], atol=1e-5))
        True
    """

    @torch.no_grad()
    def __init__(
        self,
        model: GaussianEnsemble,
        dtype: torch.dtype = torch.float32,
        members: Tensor | None = None,
    ) -> None:
        self.obs_dim = model.obs_dim
        self.members = model.members if members is None else int(members.numel())
        # cast: ``layers`` holds only EnsembleLinear (built in GaussianEnsemble.__init__).
        layers = cast(Sequence[EnsembleLinear], model.layers)
        first = layers[0]
        scale = (1.0 / model.in_std)[None, :, None]
        w1 = first.weight * scale
        b1 = first.bias - torch.matmul((model.in_mean / model.in_std)[None, None, :], first.weight)
        self.weights = [w1] + [lyr.weight.clone() for lyr in layers[1:]]
        self.biases = [b1] + [lyr.bias.clone() for lyr in layers[1:]]
        out = model.out_dim
        self.head_w = (model.head.weight[..., :out] * model.out_std).contiguous()
        self.head_b = model.head.bias[..., :out] * model.out_std + model.out_mean
        self.dtype = dtype
        self.weights = [w.to(dtype).contiguous() for w in self.weights]
        self.biases = [b.to(dtype).contiguous() for b in self.biases]
        self.head_w, self.head_b = self.head_w.to(dtype), self.head_b.to(dtype)
        if members is not None:
            keep = members.to(self.head_w.device)
            self.weights = [w[keep].contiguous() for w in self.weights]
            self.biases = [b[keep].contiguous() for b in self.biases]
            self.head_w, self.head_b = self.head_w[keep].contiguous(), self.head_b[keep]

    @torch.no_grad()
    def step_members(
        self, obs: Tensor, action: Tensor, members: Tensor | None, deterministic: bool = True
    ) -> tuple[Tensor, Tensor]:
        """Mean next observation and reward; same contract as the ensemble's method."""
        if not deterministic:
            raise ValueError("FoldedMeanModel predicts means only; use the ensemble to sample")
        x = torch.cat([obs, action], -1).to(self.dtype)
        pick = (lambda t: t) if members is None else (lambda t: t[members])
        for w, b in zip(self.weights, self.biases, strict=True):
            x = F.silu(torch.baddbmm(pick(b), x, pick(w)), inplace=True)
        out = torch.baddbmm(pick(self.head_b), x, pick(self.head_w)).float()
        return obs + out[..., : self.obs_dim], out[..., self.obs_dim :]
