name: submerged_usde
description: >-
  USDE-based control of the physical FD beam (K = 10 nodes) submerged 0.24 m, released
  from 0.01 m at 800 Hz. The controller model is the first mode of the one-mode Galerkin
  model of the same submerged beam (python -m beam_bringup.closed_loop_study --models
  prints it); the gains are inside the tip-sensing spillover limit of that plant, with a
  3 Hz measurement low-pass (see the README's closed-loop section).
primary: plant
timeout_s: 300
processes:
  controller:
    module: beam_control.controller_node
    parameters:
      # Unset settings take the thesis's defaults ((2.110), Ch. 5 gains, no low-pass).
      model_profile: thesis
      law: usde
      sample_rate_hz: 800.0
      model_stiffness_per_s2: 169.031
      model_damping_per_s: 0.175083
      model_input_gain: -0.0176194
      alpha: 2.0
      beta: 3.0
      filter_time_constant_s: 0.1
      measurement_lowpass_hz: 3.0
      stale_after_samples: 8000
  plant:
    module: beam_plant.plant_node
    parameters:
      model: fd
      nodes: 10
      submerged_length_m: 0.24
      sample_rate_hz: 800.0
      tip_release_m: 0.01
      mode: lockstep
      duration_s: 10.0
