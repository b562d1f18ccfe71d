name: default_loop
description: >-
  The plant and the controller with their defaults, as a new user starts them: the Galerkin
  plant (two modes) released from 0.01 m at 800 Hz and the 'pd' law on the model of the
  plant's first mode (model_profile plant). Only the run's length and the plant's mode are
  set: --set plant.mode=realtime for real time.
primary: plant
timeout_s: 300
processes:
  controller:
    module: beam_control.controller_node
    parameters: {}
  plant:
    module: beam_plant.plant_node
    parameters:
      mode: lockstep
      duration_s: 3.0
