# Cases of the offline closed-loop study (python -m beam_bringup.closed_loop_study), read by
# beam_bringup.closed_loop_cases. Units: alpha, beta [1/s]; filter_time_constant_s [s];
# measurement_lowpass_hz [Hz] (0 = none); kp [V/m]; kd [V s/m]; adaptation_gain = diag(Gamma)
# of (6.11); forgetting_rate_per_s [1/s]. Every plant is sampled at sample_rate_hz and
# released from the tip at 0.01 m. Floats carry a decimal point (YAML 1.1 reads 1e11 as text).

sample_rate_hz: 800.0

# Plant settings (beam_plant.plant.PlantConfig); `base` starts from another plant.
plants:
  one_mode_disturbed:
    model: thesis_one_mode
    tip_release_m: 0.01
    tip_noise_std_m: 1.0e-6
    noise_seed: 3
    disturbance_step_v: 0.2
    disturbance_step_time_s: 0.1
    disturbance_sine_amplitude_v: 0.1
    disturbance_sine_frequency_hz: 2.0
  one_mode_clean: {base: one_mode_disturbed, disturbance_step_v: 0.0,
                   disturbance_sine_amplitude_v: 0.0}
  fd10: {model: fd, nodes: 10, tip_release_m: 0.01}
  fd10_submerged: {base: fd10, submerged_length_m: 0.24}

# Controller models (5.3), k1 [1/s^2], c1 [1/s], b1 [m/(s^2 V)]. `source`:
#   thesis_one_mode: (2.110) as printed; ch3_one_mode: Ch. 3's (3.2), Theta = (0.83, 1600);
#   galerkin: the first mode of the one-mode Galerkin model of `plant` (same beam).
# `scale` multiplies k1 and c1; `input_gain_from` takes b1 of another model,
# `input_gain_sign_from` only its sign (the patch polarity).
models:
  thesis_one_mode_20_low: {source: thesis_one_mode, scale: 0.8}
  fd10_galerkin: {source: galerkin, plant: fd10}
  fd10_galerkin_20_high: {source: galerkin, plant: fd10, scale: 1.2}
  fd10_galerkin_20_low: {source: galerkin, plant: fd10, scale: 0.8}
  fd10_ch3: {source: ch3_one_mode, input_gain_from: fd10_galerkin}
  fd10_thesis_one_mode: {source: thesis_one_mode, input_gain_sign_from: fd10_galerkin}
  submerged_galerkin: {source: galerkin, plant: fd10_submerged}

# Gain sets (ControllerSettings fields). `base` starts from another set; `keep` keeps only
# the listed entries.
gains:
  none: {}
  ch5: {alpha: 20.0, beta: 100.0, filter_time_constant_s: 0.001}
  ch6: {alpha: 120.0, beta: 20.0, filter_time_constant_s: 0.001,
        adaptation_gain: [1.0e+11, 1.0e+8], forgetting_rate_per_s: 0.1}
  fd10: {alpha: 5.0, beta: 20.0, filter_time_constant_s: 0.1, measurement_lowpass_hz: 15.0}
  fd10_adaptive: {base: fd10, filter_time_constant_s: 0.03}
  # classic PD on the FD beam: damping injection only (tip velocity feedback), same low-pass
  fd10_classic: {kp: 0.0, kd: 100.0, measurement_lowpass_hz: 15.0}
  submerged: {alpha: 2.0, beta: 3.0, filter_time_constant_s: 0.1, measurement_lowpass_hz: 3.0}
  # each law's fastest-settling gains of the sweep on fd10 (checked by the slow test
  # test_gain_sweep_best_against_best)
  fd10_tuned_pd: {alpha: 30.0, beta: 40.0, measurement_lowpass_hz: 25.0}
  fd10_tuned_usde: {alpha: 30.0, beta: 30.0, measurement_lowpass_hz: 20.0,
                    filter_time_constant_s: 0.1}
  fd10_tuned_adaptive: {alpha: 30.0, beta: 30.0, measurement_lowpass_hz: 25.0,
                        filter_time_constant_s: 0.1, adaptation_gain: [1.0e+11, 1.0e+8],
                        forgetting_rate_per_s: 0.1}
  # the same on fd10_thesis_one_mode
  thesis_one_mode_tuned_pd: {alpha: 120.0, beta: 300.0, measurement_lowpass_hz: 0.0}
  thesis_one_mode_tuned_usde: {alpha: 20.0, beta: 20.0, measurement_lowpass_hz: 60.0,
                               filter_time_constant_s: 0.0007}
  thesis_one_mode_tuned_adaptive: {alpha: 5.0, beta: 300.0, measurement_lowpass_hz: 30.0,
                                   filter_time_constant_s: 0.001,
                                   adaptation_gain: [1.0e+11, 1.0e+8],
                                   forgetting_rate_per_s: 0.1}
  pd_at_thesis_one_mode_tuned_usde: {base: thesis_one_mode_tuned_usde,
                                     keep: [alpha, beta, measurement_lowpass_hz]}
  pd_at_thesis_one_mode_tuned_adaptive: {base: thesis_one_mode_tuned_adaptive,
                                         keep: [alpha, beta, measurement_lowpass_hz]}

# The cases, in the order they run and print. Each law: `law`, `gains` (a set above),
# `label` (default: the law; `{gains}` is replaced by the gains as text), `key` (the name
# speed-ups use; default: the label) and `thesis` (the thesis's figure printed beside it).
# `speedups`: lines "CASE: settling speed-up over TITLE: ..." of settling(over) /
# settling(law), for `laws` (default: all but `over`); an entry may name its own `over`
# and a `note`.
cases:
  - name: one_mode
    description: one-mode (2.110), k1 and c1 20 % low, disturbance step + sine
    plant: one_mode_disturbed
    model: thesis_one_mode_20_low
    duration_s: 5.0
    laws:
      - {law: none}
      - {law: pd, gains: ch5}
      - {law: usde, gains: ch5, thesis: 'settles faster than PD, no overshoot'}
      - {law: usde_eso, gains: ch5}
      - {law: usde_rbfnn, gains: ch5}
      - {law: adaptive, gains: ch6}
  - name: one_mode_ch6
    description: one-mode (2.110), k1 and c1 20 % low, no disturbance (Ch. 6)
    plant: one_mode_clean
    model: thesis_one_mode_20_low
    duration_s: 5.0
    laws:
      - {law: none}
      - {law: pd, gains: ch6, label: pd (Ch. 6 gains)}
      - {law: adaptive, gains: ch6, thesis: parameters estimated exactly}
    speedups:
      - {title: no control, over: none}
  - name: fd10_thesis_gains
    description: FD K = 10, one-mode Galerkin model, the thesis gains
    plant: fd10
    model: fd10_galerkin
    duration_s: 5.0
    laws:
      - {law: pd, gains: ch5, thesis: about 5 s}
      - {law: usde, gains: ch5}
      - {law: adaptive, gains: ch6, thesis: about 2 s}
  - name: fd10
    description: FD K = 10, one-mode Galerkin model, gains inside the spillover limit, 15 Hz
      low-pass
    plant: fd10
    model: fd10_galerkin
    duration_s: 15.0
    laws:
      - {law: none, thesis: about 15 s}
      - {law: pd, gains: fd10, thesis: about 5 s}
      - {law: usde, gains: fd10}
      - {law: adaptive, gains: fd10_adaptive, thesis: about 2 s}
      - {law: pd_classic, gains: fd10_classic, label: pd_classic (kd = 100 V s/m)}
    speedups:
      - {title: no control, over: none}
      - {title: pd, over: pd, laws: [usde, adaptive]}
  - name: fd10_tuned
    description: fd10 with each law at the fastest gains of the sweep (--sweep)
    plant: fd10
    model: fd10_galerkin
    duration_s: 15.0
    laws:
      - {law: pd, gains: fd10_tuned_pd, label: 'pd ({gains})', key: pd}
      - {law: usde, gains: fd10_tuned_usde, label: 'usde ({gains})', key: usde}
      - {law: adaptive, gains: fd10_tuned_adaptive, label: 'adaptive ({gains})',
         key: adaptive}
    speedups:
      - {title: pd, over: pd, laws: [usde, adaptive]}
  - name: fd10_thesis_model
    description: fd10 with the thesis one-mode model (Theta = 0.83, 1600) in the controller
    plant: fd10
    model: fd10_ch3
    duration_s: 15.0
    laws:
      - {law: pd, gains: fd10, thesis: about 5 s}
      - {law: usde, gains: fd10}
      - {law: adaptive, gains: fd10_adaptive, thesis: about 2 s}
  - name: fd10_thesis_one_mode
    description: "FD K = 10 with the thesis's (2.110) model (b1 = 9.64) in the controller and
      the thesis gains, no low-pass: Ch. 5 and Ch. 6 as printed"
    plant: fd10
    model: fd10_thesis_one_mode
    duration_s: 15.0
    laws:
      - {law: none, thesis: about 15 s}
      - {law: pd, gains: ch5}
      - {law: usde, gains: ch5, thesis: 'smoother than PD, no overshoot'}
      - {law: usde_eso, gains: ch5}
      - {law: usde_rbfnn, gains: ch5}
      - {law: pd, gains: ch6, label: pd (Ch. 6 gains), thesis: about 5 s}
      - {law: adaptive, gains: ch6, thesis: about 2 s}
    speedups:
      - title: pd
        laws:
          - {law: usde, over: pd, note: Ch. 5 gains}
          - {law: adaptive, over: pd (Ch. 6 gains), note: over pd with the Ch. 6 gains}
  - name: fd10_thesis_one_mode_tuned
    description: fd10_thesis_one_mode with each law at its fastest gains of the sweep, and pd
      at the gains of usde and of adaptive
    plant: fd10
    model: fd10_thesis_one_mode
    duration_s: 15.0
    laws:
      - {law: pd, gains: thesis_one_mode_tuned_pd, label: 'pd ({gains})'}
      - {law: usde, gains: thesis_one_mode_tuned_usde, label: 'usde ({gains})'}
      - {law: pd, gains: pd_at_thesis_one_mode_tuned_usde,
         label: "pd at usde's gains ({gains})"}
      - {law: adaptive, gains: thesis_one_mode_tuned_adaptive, label: 'adaptive ({gains})'}
      - {law: pd, gains: pd_at_thesis_one_mode_tuned_adaptive,
         label: "pd at adaptive's gains ({gains})"}
  - name: fd10_model_plus20
    description: fd10 with the controller k1 and c1 +20 %
    plant: fd10
    model: fd10_galerkin_20_high
    duration_s: 15.0
    laws:
      - {law: pd, gains: fd10}
      - {law: usde, gains: fd10}
      - {law: adaptive, gains: fd10_adaptive}
  - name: fd10_model_minus20
    description: fd10 with the controller k1 and c1 -20 %
    plant: fd10
    model: fd10_galerkin_20_low
    duration_s: 15.0
    laws:
      - {law: pd, gains: fd10}
      - {law: usde, gains: fd10}
      - {law: adaptive, gains: fd10_adaptive}
  - name: submerged
    description: FD K = 10 submerged 0.24 m, its one-mode Galerkin model, 3 Hz low-pass
    plant: fd10_submerged
    model: submerged_galerkin
    duration_s: 20.0
    laws:
      - {law: none}
      - {law: pd, gains: submerged}
      - {law: usde, gains: submerged, thesis: 'vibration reduced, output saturates'}

# Gain grids of --sweep (beam_bringup.gain_sweep): every alpha with every beta, every
# low-pass, kf per law (null: the law has none), simulated time per run [s].
sweep_grids:
  # for a controller model of the right input gain: from below fd10's (5, 20) to past the
  # spillover limit (pd settles fastest inside the grid, at (30, 40) with 25 Hz); no
  # low-pass is unstable at every gain, and kf = 0.01 diverges at every swept gain
  matched:
    alpha: [5.0, 10.0, 20.0, 30.0, 40.0]
    beta: [5.0, 10.0, 20.0, 30.0, 40.0, 60.0]
    lowpass_hz: [10.0, 15.0, 20.0, 25.0, 30.0]
    filters: {pd: [null], usde: [0.1, 0.05, 0.03], adaptive: [0.1, 0.05, 0.03]}
    duration_s: 6.0
  # for fd10_thesis_one_mode, whose controller runs at 1/62 of its loop gain: the thesis's
  # gains and kf inside a grid around them
  thesis_one_mode:
    alpha: [5.0, 10.0, 20.0, 50.0, 120.0]
    beta: [5.0, 20.0, 50.0, 100.0, 300.0]
    lowpass_hz: [0.0, 15.0, 30.0, 60.0]
    filters: {pd: [null], usde: [0.002, 0.001, 0.0007], adaptive: [0.002, 0.001, 0.0005]}
    duration_s: 10.0

# The cases --sweep runs by default, and their grids.
sweeps: {fd10: matched, fd10_thesis_model: matched, fd10_thesis_one_mode: thesis_one_mode}

# --spillover: the pd loop's spectral radius on the fd10 case over these gains and
# low-pass cut-offs; the thesis's two-mode model over the first three gains.
spillover:
  case: fd10
  gains: [[20.0, 100.0], [120.0, 20.0], [2.0, 5.0], [3.0, 7.0], [5.0, 20.0]]
  lowpass_hz: [0.0, 15.0]
  two_mode_gains: 3
