# cosim calibrate scenarios/calibrate_plastic_granulate.yaml -- MORL-A2C calibration of plastic_granulate (reference chapter 5)
material: plastic_granulate            # Table 5.1: targets, tolerance, radii, up-scaling, wall friction
adjust_density: true    # cylinder-fill density adjustment (5.2.1)
pretrain_table: agents/data/pretraining_proxy.csv
pretrain_episodes: 3000
pretrain_max_steps: 100
method: model           # plan in a response model (proxy + GP on live residuals), simulate the proposals; "steps": 5.3.1 literally
max_evaluations: 60
restart_after: 30       # 5.4: a random restart after 30 iterations without success
seed: 0
scenes:
  preset: live          # dem.scenes.*.live_config: 2 heaps of a 120 mm bed read by their outline from 16 sides (Fig. 5.12), the 210 x 275 mm drum read at its end faces over 4 s (Fig. 5.13)
eval_cache: true        # reuse live evaluations of the same state/scenes/code version (still counted per run)
