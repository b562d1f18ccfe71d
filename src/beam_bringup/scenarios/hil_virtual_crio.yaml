name: hil_virtual_crio
description: >-
  Hardware in the loop without the hardware: the bridge (beam_daq_bridge, udp backend) in
  place of the simulated plant, talking the wire protocol over loopback UDP to the virtual
  cRIO (the thesis_steel Galerkin beam behind an NI 9235 at 806.45 S/s, the NI 9262 and the
  x10 amplifier), and the pd controller at the stream's rate, with gains for the gauge's
  tip (--set controller.law=usde for the USDE law). The bridge nulls the bridge
  offset over 800 samples at rest, the virtual cRIO releases the beam from 0.01 m 2 s after
  its CONFIG, and the bridge ends the run after duration_s of measurements. Everything runs
  on the wall clock: the virtual cRIO's loop under SCHED_FIFO 51, the bridge and the
  controller at 50 (their own auto priorities, where the system allows it), the recorder at
  40. A virtual cRIO, not the bench: the figures say how the host side keeps time, not how
  the beam responds.
primary: bridge
timeout_s: 300
recorder_realtime_priority: 40
processes:
  virtual_crio:
    module: beam_daq_bridge.virtual_crio
    off_graph: true       # the bench: no recorded topic, not waited for on the graph
    parameters:
      status_log_period_s: 5.0
  controller:
    module: beam_control.controller_node
    parameters:
      law: pd
      # The NI 9235 runs 800 Hz at 50 kHz / 62 = 806.45 S/s (1.24 ms): the law's step and
      # the watchdog's period are the stream's.
      sample_rate_hz: 806.4516129032258
      # Gains for the tip the bridge computes from the gauge strain, in a loop already one
      # sample late (docs/control-design.md, "Loop delay"): with these, usde keeps damping
      # up to 5 samples late and pd further; with the profile's beta 30 and 15 Hz, usde
      # stops at 1.
      beta: 20.0
      measurement_lowpass_hz: 20.0
  bridge:
    module: beam_daq_bridge.bridge_node
    parameters:
      duration_s: 8.0
