"""``cosim calibrate scenarios/calibrate_MATERIAL.yaml``: the optimisation procedure of 5.4 (Fig. 5.9).

Steps: the material of Table 5.1 -> density adjusted by the cylinder fill -> MORL-A2C pre-trained
on the proxy table with the material's targets -> re-trained against the live DEM scenes (every
iteration printed; a fresh random state after 30 iterations without success; by default the agent
plans in a response model and only its proposals are simulated, ``method: model``, see
agents.calibration_model; ``method: steps`` is 5.3.1 literally) -> the calibrated
set, written with its provenance (coarse-graining factor included) and plots like Figs. 5.15,
5.18, 5.20 (angles and reward per iteration) and 5.14 (pre-training returns).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Literal

import typer
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator


class SceneSizes(BaseModel):
    """Overrides of the scene configs (dem.scenes.*Config fields), e.g. a tiny scene for tests."""

    model_config = ConfigDict(extra="forbid")
    preset: str = Field("live", description="Base configs: 'live' (dem.scenes.*.LIVE: the low-scatter scenes "
                        "of the live calibration) or 'default' (the config classes' defaults).")
    static: dict[str, float | str] = Field(default_factory=dict, description="LiftingCylinderConfig fields.")
    dynamic: dict[str, float | str] = Field(default_factory=dict, description="RotatingDrumConfig fields.")
    draw_down: dict[str, float] = Field(default_factory=dict, description="DrawDownConfig fields.")


class CalibrationConfig(BaseModel):
    """One calibration run; every field has a default except the material."""

    model_config = ConfigDict(extra="forbid")
    material: str = Field(description="A material of Table 5.1: plastic_granulate, wood_pellets, wet_sand.")
    static_deg: float | None = Field(None, description="Target static angle (deg); default Table 5.1.")
    dynamic_deg: float | None = Field(None, description="Target dynamic angle (deg); default Table 5.1.")
    tolerance_deg: float | None = Field(None, description="Tolerance T_n (deg); default Table 5.1.")
    adjust_density: bool = Field(True, description="Adjust the particle density by a cylinder fill (5.2.1).")
    concurrent_scenes: bool = Field(True, description="Run the drum in a second process while the heaps run "
                                    "(the same angles; on two cores an evaluation takes the longer scene).")
    pretrain_table: str | None = Field("agents/data/pretraining_proxy.csv",
                                       description="Proxy look-up table (CSV); null: no pre-training.")
    pretrain_episodes: int = Field(3000, ge=0, description="Pre-training episodes on the table.")
    pretrain_max_steps: int = Field(100, ge=1, description="Steps per pre-training episode (5.5: 100).")
    pretrain_target_jitter_deg: float = Field(3.0, ge=0, description="Targets drawn within +-this of the "
                                              "material's per pre-training episode (generalisation).")
    method: Literal["model", "steps"] = Field(
        "model", description="'model': the agent plans in a response model (proxy + GP on this run's live "
        "residuals) and only its proposals are simulated (agents.calibration_model); 'steps': the "
        "reference's 5.3.1 literally, one grid step per DEM evaluation.")
    max_evaluations: int = Field(60, ge=1, description="Live DEM evaluations before giving up.")
    restart_after: int = Field(30, ge=1, description="Iterations without success before a random restart.")
    mask_off_grid: bool = Field(True, description="Live re-training never steps off the grid (false: the "
                                "reference's -1 with the state kept, eq. 5.8).")
    seed: int = Field(0, description="Seed of the agent and of the start states.")
    validate_draw_down: bool = Field(True, description="Run the draw-down validation on the calibrated set.")
    scenes: SceneSizes = Field(default_factory=SceneSizes)
    cache_dir: str = Field("results/calibration_cache", description="Where filled scenes and live "
                           "evaluations are cached.")
    eval_cache: bool = Field(True, description="Reuse live evaluations of the same state, scenes and code "
                             "version from earlier runs (saves time; they still count as evaluations).")
    output_dir: str | None = Field(None, description="Results folder; default results/calibration/MATERIAL.")

    @model_validator(mode="after")
    def _model_needs_a_table(self) -> CalibrationConfig:
        if self.method == "model" and not self.pretrain_table:
            raise ValueError("method 'model' needs pretrain_table (the response model's prior): set "
                             "pretrain_table or use method: steps")
        return self


def load_config(path: Path) -> CalibrationConfig:
    """Read and validate a calibration YAML; errors name the file and the field."""
    if not path.exists():
        raise typer.BadParameter(f"{path}: no such file")
    try:
        data = yaml.safe_load(path.read_text()) or {}
        return CalibrationConfig.model_validate(data)
    except ValidationError as e:
        lines = [f"{path}: {'.'.join(str(x) for x in err['loc'])}: {err['msg']}" for err in e.errors()]
        raise typer.BadParameter("\n".join(lines)) from None
    except yaml.YAMLError as e:
        raise typer.BadParameter(f"{path}: not valid YAML: {e}") from None


def _typed(base, over: dict, what: str):
    """``base`` (a frozen config dataclass) with the fields of ``over``, cast to the fields' types."""
    from dataclasses import fields, replace

    types = {f.name: f.type for f in fields(base)}
    bad = sorted(set(over) - set(types))
    if bad:
        raise typer.BadParameter(f"scenes.{what}: unknown field(s) {bad}; fields: {sorted(types)}")
    cast = {k: (int(v) if types[k] in (int, "int") else str(v) if types[k] in (str, "str") else float(v))
            for k, v in over.items()}
    return replace(base, **cast)


def scene_configs(cfg: CalibrationConfig, material: str):
    """The (static, dynamic) scene configs of a run: the preset with the YAML's overrides."""
    from dem.scenes import lifting_cylinder as lc
    from dem.scenes import rotating_drum as rd

    if cfg.scenes.preset not in ("live", "default"):
        raise typer.BadParameter(f"scenes.preset='{cfg.scenes.preset}': use 'live' or 'default'")
    live = cfg.scenes.preset == "live"
    sc = lc.live_config(material) if live else lc.LiftingCylinderConfig()
    dc = rd.live_config(material) if live else rd.RotatingDrumConfig()
    return _typed(sc, cfg.scenes.static, "static"), _typed(dc, cfg.scenes.dynamic, "dynamic")


def _scenes(cfg: CalibrationConfig, bulk):
    from dem.scenes.lifting_cylinder import LiftingCylinder
    from dem.scenes.rotating_drum import RotatingDrum

    sc, dc = scene_configs(cfg, bulk.name)
    return LiftingCylinder(bulk, sc, Path(cfg.cache_dir)), RotatingDrum(bulk, dc, Path(cfg.cache_dir))


HISTORY_HEADER = "iteration,cof,cor,corf,cohesion_j_m3,static_deg,dynamic_deg,reward,evaluations"

DRAW_DOWN_MEASURED = {"wood_pellets": {"shear_angle_deg": 40.0, "aor_platform_deg": 54.0},
                      "wet_sand": {"aor_platform_deg": 66.0}}
"""The physical draw-down tests of Tables 5.6 and 5.7 (5.5's numbers are not in the text)."""


def _validate(cfg: CalibrationConfig, bulk, params: dict[str, float]) -> dict | None:
    """The draw-down test (5.1) with the calibrated parameters."""
    if not cfg.validate_draw_down:
        return None
    from dem.scenes.draw_down import DrawDown, DrawDownConfig

    dc = DrawDownConfig(**{k: (int(v) if k == "seed" else v) for k, v in cfg.scenes.draw_down.items()})
    return DrawDown(bulk, dc).run(params)


def _note(st) -> str:
    if st.reward == -1.0 and not st.new:
        return " (step off the grid: state kept)"
    return "" if st.new else " (cached)"


def run_calibration(cfg: CalibrationConfig, echo=print) -> dict:
    """The whole procedure; returns (and writes) the summary."""
    import numpy as np

    import agents.calibration_live  # noqa: F401  (first: its code version is that of the engine we import)
    from agents.calibration import CalibConfig, MorlA2C, Target, calibrate, pretrain
    from agents.calibration_plots import plot_calibration, plot_pretraining
    from dem.calibration_materials import table_5_1
    from dem.scenes.lifting_cylinder import adjust_density

    out = Path(cfg.output_dir or f"results/calibration/{cfg.material}")
    out.mkdir(parents=True, exist_ok=True)
    bulk = table_5_1(cfg.material)
    target = Target(cfg.static_deg or bulk.static_deg, cfg.dynamic_deg or bulk.dynamic_deg,
                    cfg.tolerance_deg or bulk.tolerance_deg)
    if bulk.shape != "sphere":
        echo(f"note: {cfg.material} is '{bulk.shape}' in Table 5.1: the scenes fill it as four-sphere "
             "clumps (dem.bodies_clumps)")
    static, drum = _scenes(cfg, bulk)
    if cfg.adjust_density:
        bulk, dens = adjust_density(bulk, static.cfg, Path(cfg.cache_dir))
        echo(f"density: cylinder fills gave {[round(d, 1) for d in dens]} kg/m^3 "
             f"(target {bulk.bulk_density}); "
             f"particle density {bulk.density:.1f} kg/m^3")
        static, drum = _scenes(cfg, bulk)
    static.fill()
    drum.fill()
    echo(f"{cfg.material}: targets static {target.static_deg} deg, dynamic {target.dynamic_deg} deg "
         f"+-{target.tolerance_deg}; {static.n_particles} + {drum.n_particles} particles, up-scaling "
         f"{bulk.upscaling}")
    agent = MorlA2C(CalibConfig(seed=cfg.seed))
    pre: dict = {"episodes": 0}
    prior = None
    from agents.calibration_model import smooth_table
    from agents.pretraining import load_table, surrogate_evaluator

    tables = load_table(Path(cfg.pretrain_table)) if cfg.pretrain_table else None
    if cfg.method == "model":
        prior = smooth_table(*tables)[:2]
    if cfg.pretrain_table and cfg.pretrain_episodes:
        table, fit = surrogate_evaluator(*tables)
        if prior is not None:  # the agent learns the trends of the model it will plan in
            from agents.calibration import table_evaluator

            table = table_evaluator(*prior)
        t0 = time.perf_counter()
        returns = pretrain(agent, table, target, cfg.pretrain_episodes, cfg.pretrain_max_steps, cfg.seed,
                           cfg.pretrain_target_jitter_deg)
        pre = {"episodes": cfg.pretrain_episodes, "wall_s": round(time.perf_counter() - t0, 1), **fit,
               "table": cfg.pretrain_table}
        plot_pretraining(returns, out / "pretraining_returns.png", cfg.material)
        echo(f"pre-training: {cfg.pretrain_episodes} episodes in {pre['wall_s']} s on {cfg.pretrain_table} "
             f"({fit['known_states']} simulated states, fit rms {fit['static_rms_deg']:.2f}/"
             f"{fit['dynamic_rms_deg']:.2f} deg)")

    from agents.calibration_live import LiveEvaluator

    live = LiveEvaluator(static, drum, cfg.cache_dir, use_cache=cfg.eval_cache,
                         concurrent=cfg.concurrent_scenes)
    echo(f"live evaluations cached in {live.path} ({len(live)} states there already; a state another run "
         "simulated still counts as an evaluation of this run)" if cfg.eval_cache else
         "live evaluation cache off")
    disk = {"n": 0}
    partial = out / "history_partial.csv"  # one line per iteration as it happens: a cut run keeps them
    partial.write_text(HISTORY_HEADER + "\n")

    def show(st) -> None:
        p = st.params
        with open(partial, "a") as fh:
            fh.write(",".join(f"{v:.6g}" for v in (st.iteration, *p.values(), st.static_deg, st.dynamic_deg,
                                                   st.reward, st.evaluations)) + "\n")
        src = ""
        if st.new:
            src = " (from the disk cache)" if live.from_disk > disk["n"] else ""
            disk["n"] = live.from_disk
        echo(f"iter {st.iteration:3d}  COF {p['cof']:.1f} COR {p['cor']:.1f} CORF {p['corf']:.1f} "
             f"coh {p['cohesion_j_m3']:8.0f}  static {st.static_deg:6.2f}  dynamic {st.dynamic_deg:6.2f}  "
             f"reward {st.reward:+.3f}  evals {st.evaluations}{_note(st)}{src}")

    t0 = time.perf_counter()
    if cfg.method == "model":
        from agents.calibration_model import calibrate_planned

        res = calibrate_planned(agent, live, target, prior, cfg.max_evaluations, cfg.restart_after,
                                seed=cfg.seed + 1, on_step=show)
    else:
        res = calibrate(agent, live, target, cfg.max_evaluations, cfg.restart_after, seed=cfg.seed + 1,
                        on_step=show, mask_off_grid=cfg.mask_off_grid)
    summary = {"material": bulk.provenance(), "target": target.__dict__, "success": res.success,
               "params": res.params, "angles_deg": res.angles, "evaluations": res.evaluations,
               "iterations": res.iterations, "method": cfg.method,
               "live_wall_s": round(time.perf_counter() - t0, 1),
               "pretraining": pre, "static_scene": asdict(static.cfg), "dynamic_scene": asdict(drum.cfg),
               "particles": {"static": static.n_particles, "dynamic": drum.n_particles},
               "simulated": live.simulated, "from_disk_cache": live.from_disk,
               "dem_wall_s": round(live.wall_s, 1), "eval_cache": str(live.path),
               "code_version": live.version,
               "validation": _validate(cfg, bulk, res.params) if res.success else None}
    (out / "result.json").write_text(json.dumps(summary, indent=1, default=float))
    hist = [[s.iteration, *s.params.values(), s.static_deg, s.dynamic_deg, s.reward, s.evaluations]
            for s in res.history]
    np.savetxt(out / "history.csv", np.array(hist), delimiter=",", fmt="%.6g", header=HISTORY_HEADER)
    plot_calibration(res.history, target, out / "calibration.png", cfg.material)
    if res.success:
        echo(f"calibrated {cfg.material} after {res.evaluations} DEM evaluations: {res.params}, static "
             f"{res.angles[0]:.2f} deg, dynamic {res.angles[1]:.2f} deg")
    else:
        echo(f"no parameter set within +-{target.tolerance_deg} deg after {res.evaluations} evaluations")
    if summary["validation"]:
        v = summary["validation"]
        ref = DRAW_DOWN_MEASURED.get(cfg.material, {})
        echo(f"draw-down validation: shear angle {v['shear_angle_deg']:.1f} deg, platform AoR "
             f"{v['aor_platform_deg']:.1f} deg ({int(v['particles'])} particles); physical test "
             f"(Tables 5.5-5.7): {ref or 'not given'}")
    echo(f"results in {out}")
    return summary


def register(app: typer.Typer) -> None:
    """Add ``cosim calibrate`` to the ``cosim`` app."""

    @app.command("calibrate")
    def calibrate_cmd(
        config: Annotated[Path, typer.Argument(help="Config: scenarios/calibrate_MATERIAL.yaml.")],
        max_evaluations: Annotated[int | None, typer.Option(help="Override max_evaluations.")] = None,
        output_dir: Annotated[Path | None, typer.Option(help="Override output_dir.")] = None,
    ) -> None:
        """Calibrate a material's DEM parameters to its two angles of repose (MORL-A2C, chapter 5)."""
        cfg = load_config(config)
        upd: dict = {}
        if max_evaluations is not None:
            upd["max_evaluations"] = max_evaluations
        if output_dir is not None:
            upd["output_dir"] = str(output_dir)
        summary = run_calibration(cfg.model_copy(update=upd), echo=typer.echo)
        raise typer.Exit(0 if summary["success"] else 1)
