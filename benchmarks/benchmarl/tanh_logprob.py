"""Why BenchMARL's MAPPO/IPPO went NaN on the formation task (README, "Side by side with BenchMARL"):
the log-probability of a saturated TanhNormal action, and how it moves with the location.

    .venv-benchmarl/bin/python benchmarks/benchmarl/tanh_logprob.py     # torchrl 0.11.1 (BenchMARL's)
    .venv/bin/python benchmarks/benchmarl/tanh_logprob.py               # torchrl 0.15 (ours): the same numbers

A sample whose tanh rounds to the bound is clamped, and its log-probability is computed at
atanh(clamped) ~ 8-9 instead of at the pre-tanh sample. Once the location is past that (observations
are not normalised here: coordinates reach ~30), the log-probability is -(loc - 8.5)^2 / (2 scale^2):
with BenchMARL's scale floor (biased_softplus, min 0.01) that is ~-1e5, its gradient ~5e4, and a
0.01 step of the location sends PPO's ratio to 0 or inf. Our PPO's scale is state independent and
stays near 0.2-0.6, where the same saturation costs a ratio of 0.6.
"""

import torch
from torchrl.modules import TanhNormal


def probe(loc: float, scale: float, v_max: float = 2.0) -> tuple[float, float, float, float]:
    """(action, log-prob, d log-prob / d loc, ratio after loc += 0.01) of one sample."""
    location = torch.tensor([loc], requires_grad=True)
    action = TanhNormal(location, torch.tensor([scale]), low=-v_max, high=v_max).sample()
    log_prob = TanhNormal(location, torch.tensor([scale]), low=-v_max, high=v_max).log_prob(action)
    log_prob.backward()
    moved = TanhNormal(location.detach() + 0.01, torch.tensor([scale]), low=-v_max, high=v_max).log_prob(action)
    return action.item(), log_prob.item(), location.grad.item(), torch.exp(moved - log_prob).item()


def main() -> None:
    torch.manual_seed(0)
    print("| loc | scale | action | log-prob | d log-prob / d loc | ratio after loc + 0.01 |\n|---:|---:|---:|---:|---:|---:|")
    for loc, scale in [(2.0, 0.3), (8.0, 0.3), (12.0, 0.3), (2.0, 0.01), (12.0, 0.01)]:
        action, log_prob, grad, ratio = probe(loc, scale)
        print(f"| {loc} | {scale} | {action:.7f} | {log_prob:.4g} | {grad:.4g} | {ratio:.3g} |")


if __name__ == "__main__":
    main()
