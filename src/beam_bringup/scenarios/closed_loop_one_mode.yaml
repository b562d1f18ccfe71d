name: closed_loop_one_mode
description: >-
  Ch. 5 / Ch. 6 closed loop on the one-mode (2.110) plant released from 0.01 m at 800 Hz,
  with a matched disturbance (0.2 V step from 0.1 s plus a 0.1 V, 2 Hz sine) and the
  controller's k1 and c1 20 % low. The law is a parameter: --set controller.law=pd
  (none, pd, pd_classic, usde, usde_eso, usde_rbfnn, adaptive). Gains of the Ch. 5
  simulation (alpha = 20, beta = 100, kf = 0.001).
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
      model_stiffness_per_s2: 1226.384
      model_damping_per_s: 1.296
      model_input_gain: 9.64
      alpha: 20.0
      beta: 100.0
      filter_time_constant_s: 0.001
      # Lockstep may run slower than real time (and stall on a loaded machine): the
      # watchdog trips after 10 s of wall-clock silence here, not 2.5 ms.
      stale_after_samples: 8000
  plant:
    module: beam_plant.plant_node
    parameters:
      model: thesis_one_mode
      sample_rate_hz: 800.0
      tip_release_m: 0.01
      tip_noise_std_m: 1.0e-6
      noise_seed: 3
      disturbance_step_v: 0.2
      disturbance_step_time_s: 0.1
      disturbance_sine_amplitude_v: 0.1
      disturbance_sine_frequency_hz: 2.0
      mode: lockstep
      duration_s: 5.0
