name: plant_demo
description: >-
  Physical FD beam (K = 50 nodes, dry) released from 0.01 m, free vibration for 10 s,
  lockstep with the null controller (0 V) in a second process; recorded to MCAP.
primary: plant
timeout_s: 300
processes:
  controller:
    module: beam_bringup.null_controller_node
    parameters:
      voltage_v: 0.0
  plant:
    module: beam_plant.plant_node
    parameters:
      model: fd
      nodes: 50
      sample_rate_hz: 800.0
      tip_release_m: 0.01
      mode: lockstep
      lockstep_timeout_s: 0.5
      duration_s: 10.0
      strain_noise_std: 1.0e-7
      noise_seed: 1
