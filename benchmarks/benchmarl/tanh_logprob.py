"""Why BenchMARL's MAPPO/IPPO went NaN on the formation task (README, "Side by side with BenchMARL"):
how the log-probability of a TanhNormal action, and so PPO's ratio, moves with the location when
the scale is small, and when the action is saturated.

    .venv-benchmarl/bin/python benchmarks/benchmarl/tanh_logprob.py     # torchrl 0.11.1 (BenchMARL's)
    .venv/bin/python benchmarks/benchmarl/tanh_logprob.py               # torchrl 0.15 (ours): the same numbers

The gradient of the log-probability with respect to the location grows as 1 / scale^2. BenchMARL's
scale is state dependent with a floor of 0.01 (``biased_softplus``); ours is state independent and
stays near 0.2-0.6. A sample whose tanh rounds to the bound is clamped besides, and its
log-probability is computed at atanh(clamped) ~ 8.5 instead of at the sample: past that location
(observations are not normalised here, coordinates reach ~30) it is -(loc - 8.5)^2 / (2 scale^2).
"""

import torch
from torchrl.modules import TanhNormal


def probe(loc: float, scale: float, v_max: float = 2.0) -> tuple[float, float, float, float, float]:
    """(action, log-prob, d log-prob / d loc, ratio after loc += 0.01, after loc += 0.05) of one sample."""
    location = torch.tensor([loc], requires_grad=True)
    action = TanhNormal(location, torch.tensor([scale]), low=-v_max, high=v_max).sample()
    log_prob = TanhNormal(location, torch.tensor([scale]), low=-v_max, high=v_max).log_prob(action)
    log_prob.backward()
    ratios = [
        torch.exp(TanhNormal(location.detach() + step, torch.tensor([scale]), low=-v_max, high=v_max).log_prob(action) - log_prob).item()
        for step in (0.01, 0.05)
    ]
    return action.item(), log_prob.item(), location.grad.item(), *ratios


def main() -> None:
    torch.manual_seed(0)
    print("| loc | scale | action | log-prob | d log-prob / d loc | ratio after loc + 0.01 | after loc + 0.05 |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for loc, scale in [(0.0, 0.3), (0.0, 0.01), (2.0, 0.3), (2.0, 0.01), (12.0, 0.3), (12.0, 0.01)]:
        action, log_prob, grad, small, large = probe(loc, scale)
        print(f"| {loc} | {scale} | {action:.7f} | {log_prob:.4g} | {grad:.4g} | {small:.3g} | {large:.3g} |")


if __name__ == "__main__":
    main()
