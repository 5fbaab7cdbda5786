"""Commands this package adds to ``cosim``: ``train`` and ``evaluate``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Add ``cosim train`` and ``cosim evaluate`` to the ``cosim`` app."""

    @app.command("train")
    def train(
        config: Annotated[Path, typer.Argument(help="Training config: scenarios/train_NAME.yaml.")],
        resume: Annotated[bool, typer.Option("--resume", help="Continue from the run's checkpoint.")] = False,
        progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Progress bar.")] = True,
        episodes: Annotated[int | None, typer.Option(help="Override episodes (a2c, acrl).")] = None,
        total_steps: Annotated[int | None, typer.Option(help="Override ppo.total_steps.")] = None,
        output_dir: Annotated[Path | None, typer.Option(help="Override output_dir.")] = None,
        policy_dir: Annotated[Path | None, typer.Option(help="Override policy_dir.")] = None,
    ) -> None:
        """Train an agent as the config says; logs, reward curve and checkpoints go to results/train/NAME."""
        from agents.plc_training import is_plc_grid_config, run_plc_cli  # kind: plc_grid (RL-PLC, issue 8)

        if is_plc_grid_config(config):
            run_plc_cli(config, resume, progress, output_dir)
            return
        from agents.config import load_train_config
        from agents.train import run_training

        cfg = load_train_config(config)
        updates: dict = {}
        if episodes is not None:
            updates["episodes"] = episodes
        if output_dir is not None:
            updates["output_dir"] = str(output_dir)
        if policy_dir is not None:
            updates["policy_dir"] = str(policy_dir)
        if total_steps is not None:
            updates["ppo"] = cfg.ppo.model_copy(update={"total_steps": total_steps})
        cfg = cfg.model_copy(update=updates)
        summary = run_training(cfg, resume=resume, progress=progress)
        for note in summary.notes:
            typer.echo(note)
        typer.echo(f"outputs in {cfg.out_dir()}")
        typer.echo(summary.line())

    @app.command("evaluate")
    def evaluate(
        policy: Annotated[Path, typer.Argument(help="Policy directory, e.g. agents/pretrained/NAME.")],
        episodes: Annotated[int, typer.Option("--episodes", "-n", help="Seeded greedy episodes.")] = 100,
        seed: Annotated[int, typer.Option(help="Seed of the first episode.")] = 10_000,
        progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Progress bar.")] = True,
    ) -> None:
        """Evaluate a policy greedily; last line: RESULT success_rate=... episodes=... mean_return=..."""
        from agents.evaluate import evaluate_policy_dir
        from agents.policy import PolicyError

        try:
            res = evaluate_policy_dir(policy, episodes, seed=seed, progress=progress)
        except PolicyError as exc:
            typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
            raise typer.Exit(1) from exc
        typer.echo(f"policy {policy}: {res.successes}/{res.episodes} successful, mean length "
                   f"{res.mean_length:.1f} steps")
        typer.echo(res.result_line())
