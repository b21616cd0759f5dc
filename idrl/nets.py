"""Network building blocks shared by every policy and trainer."""

from __future__ import annotations

import math

import torch
from torch import nn

from idrl.delay import split_augmented

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # the SAC range of the reference code, via a tanh rescale


def mlp(
    in_dim: int, out_dim: int, hidden: tuple[int, ...], activation: type[nn.Module] = nn.ReLU
) -> nn.Sequential:
    """A plain MLP: Linear, activation, ..., Linear."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [nn.Linear(last, width), activation()]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class Tanh(nn.Module):
    """tanh computed in float32 whatever its input: under bf16 autocast a CPU tanh on bfloat16 ran
    about twice as slow as on float32 here (torch 2.13 profile of the discriminator)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(x.float())


class SquashedGaussianActor(nn.Module):
    """The SAC actor: a Gaussian over pre-tanh actions, squashed and rescaled to the action box."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: tuple[int, ...],
        action_low: torch.Tensor,
        action_high: torch.Tensor,
    ) -> None:
        super().__init__()
        self.trunk = mlp(obs_dim, 2 * act_dim, hidden)
        self.register_buffer("action_scale", (action_high - action_low) / 2)
        self.register_buffer("action_bias", (action_high + action_low) / 2)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """The last hidden layer (auxiliary heads, such as VDPO's belief, attach here)."""
        return self.trunk[:-1](obs)

    def head(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log-std of the pre-tanh Gaussian from the last hidden layer."""
        mean, raw = self.trunk[-1](features).chunk(2, dim=-1)
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1)
        return mean, log_std

    def distribution_params(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log-std of the pre-tanh Gaussian."""
        return self.head(self.features(obs))

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic action used for evaluation and for collecting demonstrations."""
        mean, _ = self.distribution_params(obs)
        return torch.tanh(mean) * self.action_scale + self.action_bias

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action and its log-probability (with the tanh change of variables)."""
        mean, log_std = self.distribution_params(obs)
        std = log_std.exp()
        pre_tanh = mean + std * torch.randn_like(mean)
        squashed = torch.tanh(pre_tanh)
        log_prob = (-0.5 * ((pre_tanh - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = log_prob - torch.log(self.action_scale * (1 - squashed.pow(2)) + 1e-6).sum(-1)
        return squashed * self.action_scale + self.action_bias, log_prob

    def log_prob(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """log pi(action | obs) of given actions (e.g. an expert's), inverting the squashing."""
        mean, log_std = self.distribution_params(obs)
        squashed = ((action - self.action_bias) / self.action_scale).clamp(-1 + 1e-6, 1 - 1e-6)
        pre_tanh = torch.atanh(squashed)
        log_prob = (
            -0.5 * ((pre_tanh - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
        ).sum(-1)
        return log_prob - torch.log(self.action_scale * (1 - squashed.pow(2)) + 1e-6).sum(-1)


class TwinQ(nn.Module):
    """Two independent Q-networks on (observation, action), as in SAC and TD3."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.q1 = mlp(obs_dim + act_dim, 1, hidden)
        self.q2 = mlp(obs_dim + act_dim, 1, hidden)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([obs, action], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


class Belief(nn.Module):
    """A belief of s_{t-D+1}, ..., s_t given x_t = (s_{t-D}, a_{t-D..t-1}), in the units of each state's
    std: its scales are buffers set from data (`fit_scale`), so that a state's large dimensions
    (velocities) do not drown the small ones. Subclasses say how a window is predicted."""

    def __init__(self, state_dim: int, delay: int) -> None:
        super().__init__()
        self.state_dim, self.delay = state_dim, delay
        self.register_buffer("state_mean", torch.zeros(state_dim))
        self.register_buffer("state_std", torch.ones(state_dim))

    def predict(self, x: torch.Tensor, steps: int | None = None) -> torch.Tensor:
        """Predicted s_{t-D+1}, ..., s_{t-D+steps} (all D by default), shape (..., steps, S)."""
        raise NotImplementedError

    @torch.no_grad()
    def fit_scale(self, x: torch.Tensor, window: torch.Tensor, floor: float = 1e-3) -> None:
        """The scales from rows of x_t (N, ...) and of their true s_{t-D+1..t} (N, D*S)."""
        windows = window.view(len(window), -1, self.state_dim)
        path = torch.cat([x[:, None, : self.state_dim], windows], 1)  # s_{t-D}, ..., s_t
        self.state_mean.copy_(windows.reshape(-1, self.state_dim).mean(0))
        self.state_std.copy_(windows.reshape(-1, self.state_dim).std(0).clamp_min(floor))
        self._fit_steps(path, floor)

    def _fit_steps(self, path: torch.Tensor, floor: float) -> None:
        """The subclass's own scales from true paths s_{t-D}, ..., s_t (N, D + 1, S)."""

    def normalise(self, state: torch.Tensor) -> torch.Tensor:
        return (state - self.state_mean) / self.state_std

    def loss(self, x: torch.Tensor, window: torch.Tensor, horizon: int | None = None) -> torch.Tensor:
        """Squared error, in units of each state's std, of the first `horizon` predicted steps (all D
        by default) against the true s_{t-D+1}, ... (`window`: s_{t-D+1..t}, (..., D*S))."""
        steps = self.delay if horizon is None else horizon
        targets = window.reshape(*window.shape[:-1], self.delay, self.state_dim)[..., :steps, :]
        return (((self.predict(x, steps) - targets) / self.state_std) ** 2).mean()


class RolloutBelief(Belief):
    """A one-step dynamics model rolled forward over the pending actions,
    s'_{k+1} = s'_k + sigma_delta * f((s'_k - mu) / sigma, a_k), sigma_delta the std of one-step changes.

    Trained on one-step errors (horizon 1) every transition is the first of some row, so it sees all
    of them at a D-th of the cost of whole windows; a longer horizon trains it against the
    compounding of its own errors, which is what the policy's s_t suffers, at one more pass (and
    its backward) per step (results/bench-belief-horizon.md).
    """

    def __init__(self, state_dim: int, act_dim: int, delay: int, hidden: tuple[int, ...]) -> None:
        super().__init__(state_dim, delay)
        self.net = mlp(state_dim + act_dim, state_dim, hidden)
        self.register_buffer("delta_std", torch.ones(state_dim))

    def _fit_steps(self, path: torch.Tensor, floor: float) -> None:
        self.delta_std.copy_((path[:, 1:] - path[:, :-1]).reshape(-1, self.state_dim).std(0).clamp_min(floor))

    def step(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The predicted next state (any leading shape)."""
        return state + self.delta_std * self.net(torch.cat([self.normalise(state), action], -1))

    def predict(self, x: torch.Tensor, steps: int | None = None) -> torch.Tensor:
        """The model applied `steps` times to its own output."""
        state, actions = split_augmented(x, self.state_dim, self.delay)
        predicted = []
        for k in range(self.delay if steps is None else steps):
            state = self.step(state, actions[..., k, :])
            predicted.append(state)
        return torch.stack(predicted, -2)


class OffsetBelief(Belief):
    """A belief that predicts the window as offsets from s_{t-D}, s_{t-D+k} = s_{t-D} + sigma_k * f(x_t)_k,
    sigma_k the std of the true k-step changes, all D at once: no model is applied to its own output,
    so no error compounds over the D steps. Subclasses say what f is (`offsets`)."""

    def __init__(self, state_dim: int, delay: int) -> None:
        super().__init__(state_dim, delay)
        self.register_buffer("offset_std", torch.ones(delay, state_dim))

    def _fit_steps(self, path: torch.Tensor, floor: float) -> None:
        self.offset_std.copy_((path[:, 1:] - path[:, :1]).std(0).clamp_min(floor))

    def offsets(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """f(x_t) from s_{t-D} (..., S) and a_{t-D..t-1} (..., D, A): shape (..., D, S)."""
        raise NotImplementedError

    def predict(self, x: torch.Tensor, steps: int | None = None) -> torch.Tensor:
        state, actions = split_augmented(x, self.state_dim, self.delay)
        offsets = self.offsets(state, actions) * self.offset_std
        return (state[..., None, :] + offsets)[..., : self.delay if steps is None else steps, :]


class DirectBelief(OffsetBelief):
    """One MLP predicting the whole window at once from x_t (the simulator is deterministic: s_t is a
    function of x_t)."""

    def __init__(self, state_dim: int, act_dim: int, delay: int, hidden: tuple[int, ...]) -> None:
        super().__init__(state_dim, delay)
        self.net = mlp(state_dim + delay * act_dim, delay * state_dim, hidden)

    def offsets(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        flat = torch.cat([self.normalise(state), actions.flatten(-2)], -1)
        return self.net(flat).unflatten(-1, (self.delay, self.state_dim))


class TransformerBelief(OffsetBelief):
    """The reference VDPO's belief: a causal transformer over D tokens, token k embedding
    (s_{t-D}, a_{t-D+k}) plus a learned embedding of k; position k sees a_{t-D..t-D+k} only and
    predicts s_{t-D+k+1}. `hidden` = (E,) * L: width E, L pre-LayerNorm blocks of one attention head
    and a GELU MLP of width E (the reference: 256 x 3).

    It departs from the reference in three ways: it predicts offsets from s_{t-D} in each step's
    units, as `DirectBelief`; the policy sees its predicted s_t (not its last embedding), as with the
    other beliefs; and it has no dropout (the reference's 0.1 would make the belief noisy as the
    policy acts, the actor being in training mode while it collects). On a CPU it is far slower than
    the MLP beliefs (results/bench-belief-transformer.md).
    """

    def __init__(self, state_dim: int, act_dim: int, delay: int, hidden: tuple[int, ...]) -> None:
        super().__init__(state_dim, delay)
        if not hidden or len(set(hidden)) != 1:
            raise ValueError(f"a transformer belief needs (width,) * layers, not {hidden}")
        width = hidden[0]
        self.state_embedding, self.action_embedding = nn.Linear(state_dim, width), nn.Linear(act_dim, width)
        self.token = nn.Linear(2 * width, width)
        self.time_embedding = nn.Embedding(delay, width)
        self.in_norm, self.out_norm = nn.LayerNorm(width), nn.LayerNorm(width)
        block = nn.TransformerEncoderLayer(
            width, 1, dim_feedforward=width, dropout=0.0, activation="gelu", batch_first=True, norm_first=True
        )
        self.blocks = nn.TransformerEncoder(block, len(hidden), enable_nested_tensor=False)
        self.decoder = nn.Linear(width, state_dim)
        self.register_buffer(
            "causal", nn.Transformer.generate_square_subsequent_mask(delay), persistent=False
        )

    def offsets(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        lead = state.shape[:-1]
        state, actions = state.reshape(-1, self.state_dim), actions.reshape(-1, *actions.shape[-2:])
        embedded = self.state_embedding(self.normalise(state))[:, None].expand(-1, self.delay, -1)
        tokens = self.token(torch.cat([embedded, self.action_embedding(actions)], -1))
        tokens = self.in_norm(tokens + self.time_embedding.weight)
        out = self.out_norm(self.blocks(tokens, mask=self.causal, is_causal=True))
        return self.decoder(out).reshape(*lead, self.delay, self.state_dim)


BELIEFS: dict[str, type[Belief]] = {  # by spec name
    "rollout": RolloutBelief,
    "direct": DirectBelief,
    "transformer": TransformerBelief,
}


class BeliefActor(SquashedGaussianActor):
    """The squashed-Gaussian actor on (x_t, the belief's s_t): a delayed policy that sees its own
    prediction of the current state beside what it observed. The belief is trained by its own loss
    only (the policy's gradient stops at the prediction), as the reference VDPO freezes its belief
    during the policy updates."""

    def __init__(
        self,
        obs_dim: int,
        state_dim: int,
        act_dim: int,
        delay: int,
        hidden: tuple[int, ...],
        belief_hidden: tuple[int, ...],
        action_low: torch.Tensor,
        action_high: torch.Tensor,
        belief: str = "rollout",
    ) -> None:
        super().__init__(obs_dim + state_dim, act_dim, hidden, action_low, action_high)
        self.belief = BELIEFS[belief](state_dim, act_dim, delay, belief_hidden)

    def features_given(self, obs: torch.Tensor, belief: torch.Tensor) -> torch.Tensor:
        """The last hidden layer given the belief's predicted s_t (so training computes it once)."""
        return self.trunk[:-1](torch.cat([obs, self.belief.normalise(belief.detach())], -1))

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        return self.features_given(obs, self.belief.predict(obs)[..., -1, :])
