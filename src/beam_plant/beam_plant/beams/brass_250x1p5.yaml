# Brass C260 strip, 250 mm x 25 mm x 1.5 mm (not in the thesis).
# Material: typical handbook values; the Kelvin-Voigt factor gives
# a first-mode damping ratio of the order of the thesis beam's. Patch: the thesis's piezo
# ceramics (Bin Wang, PhD thesis, 2022, Table 1.2), 0.5 mm thick.
format: 1
name: brass_250x1p5
source: handbook values of brass C260; patch of Bin Wang, PhD thesis, 2022, Table 1.2
material:
  youngs_modulus_pa: 100.0e9
  density_kg_m3: 8500.0
  kelvin_voigt_pa_s: 1.9e7
geometry:
  length_m: 0.25
  width_m: 0.025
  thickness_m: 0.0015
patch:
  start_m: 0.010
  end_m: 0.071
  youngs_modulus_pa: 7.06e10
  d31_m_per_v: -1.8e-10
  thickness_m: 0.0005       # r_a = (h + t_p) / 2
gauge:
  position_m: 0.09
fluid:                      # dry unless submerged_length_m says otherwise
  density_kg_m3: 1000.0
  viscosity_pa_s: 1.0e-3
  gap_m: 0.01
  submerged_length_m: 0.0   # added_mass_coefficient: the potential-flow default pi b^2 / (4 A)
