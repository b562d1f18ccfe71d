name: closed_loop_fd
description: >-
  Ch. 5 / Ch. 6 closed loop on the physical FD beam (K = 10 nodes, 20 states, dry) released
  from 0.01 m at 800 Hz. The controller model is the first mode of the one-mode Galerkin
  model of the same beam (python -m beam_bringup.closed_loop_study --models); the thesis's
  gains are unstable on this plant (tip-sensing spillover into mode 2), so these are inside
  the spillover limit, with a 15 Hz measurement low-pass. The law is a parameter:
  --set controller.law=pd (kf = 0.1 for usde, 0.03 for adaptive).
primary: plant
timeout_s: 300
processes:
  controller:
    module: beam_control.controller_node
    parameters:
      # Unset settings take the thesis's defaults ((2.110), Ch. 5 gains, no low-pass).
      model_profile: thesis
      law: pd
      sample_rate_hz: 800.0
      model_stiffness_per_s2: 1533.53
      model_damping_per_s: 0.778682
      model_input_gain: -0.159851
      alpha: 5.0
      beta: 20.0
      filter_time_constant_s: 0.1
      measurement_lowpass_hz: 15.0
      stale_after_samples: 8000
  plant:
    module: beam_plant.plant_node
    parameters:
      model: fd
      nodes: 10
      sample_rate_hz: 800.0
      tip_release_m: 0.01
      mode: lockstep
      duration_s: 15.0
