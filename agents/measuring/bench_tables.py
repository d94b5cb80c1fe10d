"""The Markdown tables ``uav-tw bench rl`` and ``uav-tw bench optimizers`` print, made
from what :func:`agents.measuring.bench_rl.bench_rl`, :func:`~agents.measuring.bench_rl.bench_rllib`
and :func:`agents.measuring.bench_optimizers.bench_optimizers` return (``bench env`` has
:func:`agents.measuring.bench_env.format_env_report`)."""

from __future__ import annotations

from typing import Any

__all__ = ["format_optimizer_tables", "format_rl_report", "format_rllib_report"]


def format_rl_report(rates: dict[str, float | None]) -> str:
    """PPO agent-steps/s through our adapter and through SuperSuit (``rates`` from
    :func:`~agents.measuring.bench_rl.bench_rl`), and their ratio."""
    ours, theirs = rates["ours"], rates["supersuit"]
    lines = ["| route | PPO agent-steps/s |", "|---|---:|",
             f"| our UAVVecEnv adapter | {ours:,.0f} |"]
    if theirs is None:
        lines.append("| SuperSuit black_death_v3 | not installed (pip install supersuit) |")
    else:
        lines += [f"| SuperSuit black_death_v3 + concat_vec_envs | {theirs:,.0f} |", "",
                  f"ours / SuperSuit = {ours / theirs:.2f}x"]
    return "\n".join(lines)


def format_rllib_report(results: dict[tuple[str, int, int], dict[str, Any]]) -> str:
    """Our adapter (the ``("sb3", 0, n_envs)`` row) and RLlib PPO with each (route, env
    runners, scenarios per runner) of ``results`` (from
    :func:`~agents.measuring.bench_rl.bench_rllib`): each row's learner samples/s over
    its timed rounds, its slowest and fastest round, its UAV-steps of flying UAVs/s and
    their share of the samples (SB3's samples include the adapter's idle slots, RLlib's
    do not), its start-up, then each RLlib row against the adapter in both rates."""
    lines = ["| route | learner samples/s | slowest - fastest round | flying UAV-steps/s"
             " | flying share | start-up (s) |",
             "|---|---:|---:|---:|---:|---:|"]
    ours = None
    for (route, n, envs), r in results.items():
        if route == "sb3":
            ours = r
            name = f"SB3 through our UAVVecEnv adapter ({envs} scenarios)"
        else:
            name = f"RLlib {route}, {n} env runner(s) x {envs} scenario(s)"
        extra = f" (+ {r['ray_init']:.1f} s Ray start)" if r["ray_init"] else ""
        lines.append(f"| {name} | {r['rate']:,.0f} | {r['low']:,.0f} - {r['high']:,.0f} |"
                     f" {r['live_rate']:,.0f} | {r['live_share']:.0%} |"
                     f" {r['startup']:.1f}{extra} |")
    lines.append("")
    for (route, n, envs), r in results.items():
        if route != "sb3" and ours:
            lines.append(f"RLlib {route} with {n} env runner(s) x {envs} scenario(s) /"
                         f" adapter = {r['rate'] / ours['rate']:.2f}x in learner samples,"
                         f" {r['live_rate'] / ours['live_rate']:.2f}x in flying UAV-steps")
    return "\n".join(lines)


def format_optimizer_tables(rows: list[dict[str, Any]]) -> str:
    """The optimiser table and, where peers ran, ours against the peers of the same
    algorithm (``rows`` from :func:`~agents.measuring.bench_optimizers.bench_optimizers`)."""
    from .bench_optimizers import format_optimizer_report, format_peer_comparison, peer_comparison

    text = format_optimizer_report(rows)
    pairs = peer_comparison(rows)
    if pairs:
        text += ("\n\nOurs against the peers of the same algorithm (one-sided Mann-Whitney U "
                 "over the seeds' final costs; p < 0.05: ours worse):\n\n"
                 + format_peer_comparison(pairs))
    return text
