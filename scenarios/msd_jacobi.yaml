# Two-mass oscillator split into two pythonfmu FMUs, coupled force-displacement (Jacobi).
#
#   wall --k1,c1-- [m1] ==F_c== kc,cc ==x1,v1==> [m2] --k2,c2-- wall
#        mass1 (fmu/examples/msd_mass1.py)        mass2 (fmu/examples/msd_mass2.py)
name: msd_jacobi
description: Two-mass oscillator as two FMUs, Jacobi coupling (both see last step's outputs)
start_time: 0.0          # s
stop_time: 10.0          # s
step_size: 0.01          # s, communication step
algorithm: jacobi        # or gauss-seidel (stepped in the order listed)
participants:
  - name: mass1
    kind: fmu
    source: ../fmu/examples/msd_mass1.py   # a pythonfmu script: built into ~/.cache/dem-cosim/fmus
    parameters: {m1: 1.0, k1: 10.0, c1: 0.1}          # kg, N/m, N s/m
    start_values: {x1: 1.0, v1: 0.0}                  # m, m/s
  - name: mass2
    kind: fmu
    source: ../fmu/examples/msd_mass2.py
    parameters: {m2: 1.0, k2: 10.0, c2: 0.1, kc: 20.0, cc: 0.2}
    start_values: {x2: 0.0, v2: 0.0}
connections:
  - {from: mass1.x1, to: mass2.x1}
  - {from: mass1.v1, to: mass2.v1}
  - {from: mass2.F_c, to: mass1.F_c}
events:
  - {time: 5.0, variable: mass1.F_c, action: bias, value: 2.0}   # N, a push on mass 1 from t = 5 s
recording:
  variables: [mass1.x1, mass2.x2, mass2.F_c]
  every: 1
  format: csv
