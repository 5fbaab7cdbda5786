# cosim calibrate scenarios/calibrate_wood_pellets.yaml -- MORL-A2C calibration of wood_pellets (reference chapter 5)
# The pellets are four-sphere clumps (Table 5.1 "Multi-Sphere", 5.2.1: four overlapping 4 mm spheres
# in a row, a rod 20 mm long), stepped by the compiled clump loop (dem/kernels/clumps.py).
material: wood_pellets            # Table 5.1: targets 36.6/42.8 deg +-1, radius 4 mm, up-scaling 1.0, wall friction
adjust_density: true    # cylinder-fill density adjustment (5.2.1): ~1328 kg/m^3 for 664.7 kg/m^3 bulk
pretrain_table: agents/data/pretraining_proxy.csv   # a sphere proxy, as in the reference (5.4: pre-trained on spheres)
pretrain_episodes: 3000
pretrain_max_steps: 100
method: model           # plan in a response model (proxy + GP on live residuals), simulate the proposals; "steps": 5.3.1 literally
max_evaluations: 60
restart_after: 30       # 5.4: a random restart after 30 iterations without success
seed: 0
scenes:
  preset: live          # dem.scenes.*.live_config: 2 heaps read on four sides (Fig. 5.12), the 210 x 275 mm drum at its end faces (Fig. 5.13), dt 6.5e-5 s
eval_cache: true        # reuse live evaluations of the same state/scenes/code version (still counted per run)
